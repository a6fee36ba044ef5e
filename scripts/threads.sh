#!/usr/bin/env bash
# Runs the thread measurements (examples/threads.rs) over the matrix of pool sizes and
# cores: one line per (work, strategy, threads), the median of several runs.
#
#   scripts/threads.sh              1 and 2 threads on one and two cores, and the
#                                   oversubscribed pools (2 threads on 1 core, 4 on 2)
#   scripts/threads.sh 1 2 4 8 16   these pool sizes, each on as many cores (the
#                                   matrix for a machine with 16 cores or more)
#   THREADS_QUICK=1 scripts/threads.sh      small sizes, a smoke test
#
# THREADS_WORK, THREADS_RUNS and THREADS_BATCH_MS pass through (see the example).
# Pinning uses taskset where it exists; without it the pools run unpinned.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

cargo build --release --example threads
target_dir="${CARGO_TARGET_DIR:-$root/target}"
bin="$target_dir/release/examples/threads"

# Each entry: "cores threads"; cores 0..cores-1 are used.
runs=()
if [ "$#" -gt 0 ]; then
    for t in "$@"; do
        runs+=("$t $t")
    done
else
    runs=("1 1" "2 2" "1 2" "2 4")
fi

available="$(nproc)"
for entry in "${runs[@]}"; do
    read -r cores threads <<<"$entry"
    if [ "$cores" -gt "$available" ]; then
        echo "# skipped: $threads threads on $cores cores (only $available available)"
        continue
    fi
    echo "# $threads threads on $cores cores"
    if command -v taskset >/dev/null; then
        RAYON_NUM_THREADS="$threads" taskset -c "0-$((cores - 1))" "$bin"
    else
        RAYON_NUM_THREADS="$threads" "$bin"
    fi
done
