#!/usr/bin/env bash
# Builds the Sinew app for the browser and serves it on http://127.0.0.1:8080/.
#
#   scripts/web.sh              release build, wasm-bindgen, serve
#   scripts/web.sh --opt        the same, then shrink the bundle with wasm-opt -O2
#   scripts/web.sh --no-serve   build only (with or without --opt)
#   scripts/web.sh --debug      a debug build (faster to compile, bigger and slower)
#
# Needs the wasm32-unknown-unknown target and wasm-bindgen-cli at the same version as the
# wasm-bindgen crate in Cargo.lock (0.2.130). --opt needs binaryen's wasm-opt, version 116
# or later (older ones turn wasm-bindgen's externref table into a funcref table and the
# page fails to start); set WASM_OPT to its path if it is not the one on PATH.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

serve=1
optimize=0
profile=release
port="${PORT:-8080}"
for arg in "$@"; do
  case "$arg" in
    --no-serve) serve=0 ;;
    --opt) optimize=1 ;;
    --debug) profile=debug ;;
    -h|--help) sed -n '2,13p' "$0"; exit 0 ;;
    *) echo "web.sh: unknown argument $arg (try --help)" >&2; exit 2 ;;
  esac
done

wasm_bindgen_version=0.2.130

if ! rustup target list --installed 2>/dev/null | grep -qx wasm32-unknown-unknown; then
  echo "web.sh: the wasm32 target is missing; install it with:" >&2
  echo "    rustup target add wasm32-unknown-unknown" >&2
  exit 1
fi

profile_flag=()
if [ "$profile" = release ]; then
  profile_flag=(--release)
fi
echo "==> cargo build -p sinew-app --lib ${profile_flag[*]} --target wasm32-unknown-unknown"
cargo build -p sinew-app --lib "${profile_flag[@]}" --target wasm32-unknown-unknown

target_dir="$(cargo metadata --format-version 1 --no-deps 2>/dev/null \
  | python3 -c 'import json, sys; print(json.load(sys.stdin)["target_directory"])' 2>/dev/null \
  || echo "$root/target")"
wasm="$target_dir/wasm32-unknown-unknown/$profile/sinew_app.wasm"
if [ ! -f "$wasm" ]; then
  echo "web.sh: $wasm was not built" >&2
  exit 1
fi

if ! command -v wasm-bindgen >/dev/null 2>&1; then
  echo "web.sh: wasm-bindgen is not installed. Install the CLI matching Cargo.lock with:" >&2
  echo "    cargo install wasm-bindgen-cli --version $wasm_bindgen_version" >&2
  exit 1
fi
installed="$(wasm-bindgen --version | awk '{print $2}')"
if [ "$installed" != "$wasm_bindgen_version" ]; then
  echo "web.sh: warning: wasm-bindgen $installed is installed, the crate is $wasm_bindgen_version;" >&2
  echo "        if bindgen fails, run: cargo install wasm-bindgen-cli --version $wasm_bindgen_version" >&2
fi

echo "==> wasm-bindgen --target web --no-typescript --out-dir web/pkg"
rm -rf web/pkg
wasm-bindgen --target web --no-typescript --out-dir web/pkg "$wasm"

if [ "$optimize" = 1 ]; then
  wasm_opt="${WASM_OPT:-wasm-opt}"
  if ! command -v "$wasm_opt" >/dev/null 2>&1; then
    echo "web.sh: --opt needs binaryen's wasm-opt (116 or later); set WASM_OPT or install it" >&2
    exit 1
  fi
  opt_version="$("$wasm_opt" --version | grep -o 'version [0-9]*' | awk '{print $2}')"
  if [ -z "$opt_version" ] || [ "$opt_version" -lt 116 ]; then
    echo "web.sh: $wasm_opt is version ${opt_version:-unknown}; 116 or later is needed" >&2
    exit 1
  fi
  echo "==> $wasm_opt -O2 (version $opt_version)"
  "$wasm_opt" -O2 --enable-reference-types --enable-bulk-memory \
    --enable-nontrapping-float-to-int --enable-sign-ext --enable-mutable-globals \
    --enable-multivalue -o web/pkg/sinew_app_bg.wasm.opt web/pkg/sinew_app_bg.wasm
  mv web/pkg/sinew_app_bg.wasm.opt web/pkg/sinew_app_bg.wasm
fi

ls -l web/pkg
if [ "$serve" = 1 ]; then
  echo "==> serving web/ on http://127.0.0.1:$port/ (Ctrl-C to stop)"
  exec python3 -m http.server --bind 127.0.0.1 "$port" --directory web
fi
