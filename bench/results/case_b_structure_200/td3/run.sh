#!/bin/bash
# case B, TD3 beside SAC: /work/case-b5/run.sh's plan (structure action, print-gated reward, permission to seed,
# 200 training plays, 10 held-out episodes every 50 plays) with --algos td3, from the same 500 random plays
# (data/, random/ and constant/ copied from /work/case-b5/printable). The code of 9cc9ae2.
cd /work/case-b8
export PYTHONPATH=/work/case-b8/tree XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1" OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1
/work/main/.venv/bin/python -m agent.cli --log-level INFO reproduce case-b --seeds 5 --algos td3 --backend sbx --action structure --plays 400 --precollect 500 --eval-every 50 --eval-episodes 10 --random-episodes 20 --jobs 2 --no-progress --out /work/case-b8/td3 --reward '{"proximity_when": "printable"}' "$@"
# Grown at 14:40 UTC 2026-12-17 from 200 to 400 plays (reproduce.json and the runs' run.json edited; they continue from their play-200 checkpoints); the figures at plays 0-200 in bench/RESULTS.md were read before.
# Stopped at 15:02 UTC with seeds 0-3 at 400 plays and seed 4 at ~220 (resumable).
