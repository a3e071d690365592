#!/bin/bash
# ABBA of bench/printing_http.py: A = a worktree of the start commit ($1), B = this tree; cp4t runs on B only (A has
# no cp4t: its row's A is cp4). One line per run: tree, encoder, load average, the p50 of the round trip and stages.
A=${1:?worktree of the start commit}; B=$(cd "$(dirname "$0")/../../.." && pwd); PRINTS=${PRINTS:-40}
run() {  # tree encoder
  local out; out=$(cd "$1" && nice -n 5 "$B/.venv/bin/python" bench/printing_http.py --prints "$PRINTS" --random 50 \
    --sessions 1 --encoder "$2" 2>/dev/null)
  printf '%s %-9s load %s | %s\n' "$([ "$1" = "$A" ] && echo A || echo B)" "$2" "$(cut -d' ' -f1 /proc/loadavg)" \
    "$(echo "$out" | awk '/HTTP round trip|^  (union|toolpath|measure|planning|printability|sdf|encode|total|HTTP \+ IPC)/ {
      n=$NF; p=$(NF-2); sub(/^ +/,""); k=$0; sub(/ +[0-9.]+ +[0-9.]+ +[0-9.]+$/,"",k); printf "%s %s, ", k, p} END {print ""}' | head -c 400)"
}
for tree in "$A" "$B" "$B" "$A"; do
  for enc in heights16 cae144 cp4 cp4t; do
    if [ "$enc" = cp4t ] && [ "$tree" = "$A" ]; then continue; fi
    run "$tree" "$enc"
  done
done
