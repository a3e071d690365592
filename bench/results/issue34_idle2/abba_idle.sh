#!/bin/bash
# idle ABBA: A = 1135e60, B = HEAD; printing_http.py --prints 40 --random 50 --sessions 1
for ENC in cae144 cp4; do
  for t in /work/code/h34before /work/code/head /work/code/head /work/code/h34before; do
    o=$(cd $t && PYTHONPATH=$t timeout 300 /work/main/.venv/bin/python bench/printing_http.py --prints 40 --random 50 --sessions 1 --encoder $ENC 2>/dev/null)
    echo "== $t $ENC load $(cut -d' ' -f1 /proc/loadavg)"
    echo "$o" | grep -E "HTTP round trip|^  (sdf|encode|total|HTTP \+ IPC)" | head -5
  done
done
