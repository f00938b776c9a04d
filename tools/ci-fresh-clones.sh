#!/usr/bin/env bash
# ci-fresh-clones.sh [OUT]: issue 22's proof. Three fresh clones of this repository's
# HEAD, .ci/run in each, one after the other (a fresh XDG_CACHE_HOME each, so numba
# compiles and the SocketCAN VM boots as on a new machine); run b beside two busy
# processes (`yes > /dev/null`). Logs and one summary line per run go to OUT
# (default /tmp/ci-fresh-clones). Takes 45-60 minutes on a 2-core machine.
set -uo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
OUT=${1:-/tmp/ci-fresh-clones}
mkdir -p "$OUT"; : > "$OUT/summary"
for run in a b c; do
  dir="$OUT/clone-$run"; rm -rf "$dir" "$dir-cache"
  git clone -q "$ROOT" "$dir"
  hogs=()
  if [ $run = b ]; then yes > /dev/null & hogs+=($!); yes > /dev/null & hogs+=($!); fi
  start=$(date +%s)
  (cd "$dir" && XDG_CACHE_HOME="$dir-cache" .ci/run > "$OUT/run-$run.log" 2>&1); rc=$?
  end=$(date +%s)
  for h in "${hogs[@]}"; do kill "$h"; done
  echo "run $run ($([ $run = b ] && echo 'two yes' || echo idle)) commit $(git -C "$dir" rev-parse --short HEAD)" \
       "rc $rc $((end - start)) s: $(grep -E '(passed|failed).* in [0-9.]+s' "$OUT/run-$run.log" | tail -1)" | tee -a "$OUT/summary"
done
