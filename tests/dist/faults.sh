#!/usr/bin/env bash
# A rank that raises an error, and a rank that is killed, must end the whole MPI job quickly
# with a non-zero exit and the rank named, never hang (docs/design/0064).
# Usage: tests/dist/faults.sh <dist_ppo_test>
set -uo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
prog="$1"
status=0
check() {  # mode, text the output must hold
  local mode="$1" want="$2" out rc start
  start=$(date +%s)
  out="$(timeout 60 bash "$here/mpirun.sh" 2 "$prog" "$mode" 2>&1)"; rc=$?
  local took=$(( $(date +%s) - start ))
  if [ "$rc" -eq 0 ] || [ "$rc" -eq 124 ]; then
    echo "FAIL $mode: exit $rc after ${took}s (want non-zero, under 60 s)"; echo "$out" | tail -20; status=1; return
  fi
  if ! grep -q -- "$want" <<<"$out"; then
    echo "FAIL $mode: exit $rc but the output lacks '$want'"; echo "$out" | tail -20; status=1; return
  fi
  echo "ok $mode: exit $rc after ${took}s, output names '$want'"
}
check throw "rank 1 of 2: an injected fault in iteration 2"
check kill "signal 9"
exit $status
