#!/bin/bash
# case B, TD3 with checkpoint selection: the plan of bench/results/case_b_structure_200/td3 (structure action,
# print-gated reward, permission to seed, 500 random plays, 200 training plays) evaluated every 25 plays on 10
# held-out episodes and 10 validation episodes (--select-episodes 10).
# The code of commit 02c8620.
cd /work/case-b12
export PYTHONPATH=/work/case-b12/tree XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1" OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1
common=(--log-level INFO reproduce case-b --seeds 5 --algos td3 --backend sbx --action structure --plays 200 --precollect 500 --eval-every 25 --eval-episodes 10 --select-episodes 10 --random-episodes 20 --jobs 2 --no-progress --reward '{"proximity_when": "printable"}')
/work/main/.venv/bin/python -m agent.cli "${common[@]}" --out /work/case-b12/td3 "$@"
# The second plan (Adam's rate 1e-4) was stopped before it started at 00:10 UTC 2026-12-22 (core time).
