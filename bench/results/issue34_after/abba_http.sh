#!/bin/bash
# ABBA of bench/printing_http.py on cae144: A = a worktree of the start commit ($1), B = this tree, ROUNDS rounds of
# A B B A. One line per run: tree, load average, the p50 (ms) of the round trip, the scene's total and the overhead.
A=${1:?worktree of the start commit}; B=$(cd "$(dirname "$0")/../../.." && pwd); PRINTS=${PRINTS:-60}
ENC=${ENC:-cae144}; ROUNDS=${ROUNDS:-2}
run() {  # tree
  local out; out=$(cd "$1" && nice -n 5 "$B/.venv/bin/python" bench/printing_http.py --prints "$PRINTS" --random 10 \
    --sessions 1 --encoder "$ENC" 2>/dev/null)
  printf '%s %s load %s | %s\n' "$([ "$1" = "$A" ] && echo A || echo B)" "$ENC" "$(cut -d' ' -f1 /proc/loadavg)" \
    "$(echo "$out" | awk '/HTTP round trip|^  (state_mesh|planning|printability|toolpath|union|measure|sdf|encode|total|HTTP \+ IPC)/ {
      p=$(NF-2); sub(/^ +/,""); k=$0; sub(/ +[0-9.]+ +[0-9.]+ +[0-9.]+$/,"",k); printf "%s %s, ", k, p} END {print ""}')"
}
for _ in $(seq "$ROUNDS"); do
  for tree in "$A" "$B" "$B" "$A"; do run "$tree"; done
done
