#!/bin/bash
# case B WITHOUT permission to seed, 5 seeds x SAC (sbx), the structure-relative pose action, the print-gated reward:
# 500 random plays, 300 training plays, evaluations of 10 held-out episodes every 50 plays. Resumable.
# Cut at 10:08 UTC (a session of 3 h): 300 plays -> 200 (reproduce.json edited to match), run beside the seeded plan;
# stopped at 60 plays of seed 0 that session, continued from its checkpoint and finished 2026-12-17 12:26-13:58 UTC.
cd /work/case-b5
export PYTHONPATH=/work/case-b5/tree XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1" OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1
/work/main/.venv/bin/python -m agent.cli --log-level INFO reproduce case-b --seeds 5 --algos sac --backend sbx --action structure --plays 200 --precollect 500 --eval-every 50 --eval-episodes 10 --random-episodes 20 --jobs 1 --no-progress --out /work/case-b5/noseed --reward '{"proximity_when": "printable"}' --config '{"seed_on_table": false}' "$@"
