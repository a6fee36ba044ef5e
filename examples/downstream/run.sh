#!/usr/bin/env bash
# Builds and runs this project against the packaged Sinew crates: unpacks the `.crate`
# files that `cargo package --workspace` wrote under `$CARGO_TARGET_DIR/package` into
# `vendor/`, then `cargo run`s with the same target directory, so the dependencies the
# packaging verify compiled are reused.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}"
export SINEW_TESTDATA="${SINEW_TESTDATA:-$root/../shared}"
case "$SINEW_TESTDATA" in /*) ;; *) SINEW_TESTDATA="$root/$SINEW_TESTDATA" ;; esac
rm -rf "$here/vendor"
mkdir -p "$here/vendor"
for name in sinew sinew-geometry sinew-solver sinew-shaders; do
  crate="$CARGO_TARGET_DIR/package/$name-0.1.0.crate"
  [ -f "$crate" ] || { echo "missing $crate: run cargo package --workspace first" >&2; exit 1; }
  tar -xzf "$crate" -C "$here/vendor"
done
cd "$here"
# Start from the workspace's lock file, so the dependencies resolve to the versions the
# workspace (and the packaging verify) compiled, and nothing is compiled twice.
cp "$root/Cargo.lock" Cargo.lock
exec cargo run
