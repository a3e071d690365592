#!/bin/bash
# ABBA of bench/printing_stages.py (in-process, no HTTP): A = a worktree of the start commit ($1), B = this tree;
# cp4t on B only. CLOCK=wall|cpu. One JSON line per run, with the load average before it.
A=${1:?worktree of the start commit}; B=$(cd "$(dirname "$0")/../../.." && pwd); CLOCK=${CLOCK:-cpu}
for tree in "$A" "$B" "$B" "$A"; do
  for enc in heights16 cae144 cp4 cp4t; do
    if [ "$enc" = cp4t ] && [ "$tree" = "$A" ]; then continue; fi
    printf '%s load %s ' "$([ "$tree" = "$A" ] && echo A || echo B)" "$(cut -d' ' -f1 /proc/loadavg)"
    nice -n 5 "$B/.venv/bin/python" "$B/bench/printing_stages.py" --encoder "$enc" --prints 40 --clock "$CLOCK" \
      --root "$tree" 2>/dev/null | tail -1
  done
done
