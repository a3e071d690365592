#!/bin/bash
# case B, 5 seeds x SAC (sbx), the structure-relative pose action, the print-gated reward, permission to seed, the
# heights16 observation (commit 2853f3b): /work/case-b5/run.sh (CP-4) with the height field. 500 random plays,
# 200 training plays, evaluations of 10 held-out episodes every 50 plays. Resumable.
cd /work/case-b6
export PYTHONPATH=/work/case-b6/tree XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1" OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1
/work/main/.venv/bin/python -m agent.cli --log-level INFO reproduce case-b --seeds 5 --algos sac --backend sbx --action structure --plays 200 --precollect 500 --eval-every 50 --eval-episodes 10 --random-episodes 20 --jobs 2 --no-progress --out /work/case-b6/heights --reward '{"proximity_when": "printable"}' --config '{"encoder": "heights16"}' "$@"
