#!/bin/sh
# Reference weights and timings of libigl's bounded biharmonic weights for Sinew's tests
# and benchmarks. Creates a throw-away virtual environment in a temporary folder, installs
# the PyPI package `libigl` (version pinned below) and numpy there, and runs:
#
#   reference.py  tests/data/bbw_arm.{mesh,tgf} -> tests/data/bbw_arm_expected.dmat
#                 (weights) and tests/data/bbw_arm_bc.txt (libigl's boundary conditions)
#   timing.py     MESH TGF: libigl's bbw on the hand of benches/bbw.rs, timed
#
# Usage, from the repository root:
#   cargo run --release --example 23_bbw -- --write tests/data      # bbw_arm.* (and bbw_hand.*)
#   sh tools/bbw-reference/run.sh reference
#   sh tools/bbw-reference/run.sh timing DIR/bbw_hand.mesh DIR/bbw_hand.tgf
set -eu
LIBIGL_VERSION=2.6.3
here=$(cd "$(dirname "$0")" && pwd)
venv=$(mktemp -d)/venv
python3 -m venv "$venv"
"$venv/bin/pip" install --quiet "libigl==$LIBIGL_VERSION" numpy
what=${1:-reference}
[ $# -gt 0 ] && shift
case "$what" in
  reference) "$venv/bin/python" "$here/reference.py" "$@" ;;
  timing) "$venv/bin/python" "$here/timing.py" "$@" ;;
  *) echo "usage: run.sh reference | timing MESH TGF" >&2; exit 2 ;;
esac
