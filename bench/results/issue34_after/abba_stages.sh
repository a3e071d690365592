#!/bin/bash
# ABBA of bench/printing_stages.py (in-process, no HTTP; the scene's after_reply after each call, untimed, as in a
# worker; a tree without it: nothing): A = a worktree of the start commit ($1), B = this tree, ROUNDS rounds of
# A B B A. CLOCK=cpu|wall, ENC (cae144). One JSON line per run, with the load average before it.
A=${1:?worktree of the start commit}; B=$(cd "$(dirname "$0")/../../.." && pwd)
CLOCK=${CLOCK:-cpu}; ENC=${ENC:-cae144}; ROUNDS=${ROUNDS:-2}; PRINTS=${PRINTS:-60}
for _ in $(seq "$ROUNDS"); do
  for tree in "$A" "$B" "$B" "$A"; do
    printf '%s load %s ' "$([ "$tree" = "$A" ] && echo A || echo B)" "$(cut -d' ' -f1 /proc/loadavg)"
    nice -n 5 "$B/.venv/bin/python" "$B/bench/printing_stages.py" --encoder "$ENC" --prints "$PRINTS" \
      --clock "$CLOCK" --root "$tree" 2>/dev/null | tail -1
  done
done
