#!/bin/bash
# case B, 5 seeds, the structure-relative pose action (--action structure): the print-gated reward, then the
# paper's (SAC, sbx, permission to seed), 100 random plays, 100 training plays, evaluations of 10 held-out episodes
# every 50 plays -- the pose-action pilot of /work/case-b2 with the other action. Resumable.
cd /work/case-b3
export PYTHONPATH=/work/case-b3/tree XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1" OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1
common="reproduce case-b --seeds 5 --algos sac --backend sbx --action structure --plays 100 --precollect 100 --eval-every 50 --eval-episodes 10 --random-episodes 20 --jobs 2 --no-progress"
/work/main/.venv/bin/python -m agent.cli --log-level INFO $common --out /work/case-b3/printable --reward '{"proximity_when": "printable"}'
/work/main/.venv/bin/python -m agent.cli --log-level INFO $common --out /work/case-b3/paper
