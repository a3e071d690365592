#!/bin/bash
# case B, TD3 with checkpoint selection and Adam's rate 1e-4 (3e-4 is the paper's): otherwise the plan of
# bench/results/case_b_select/td3_cp4 (structure action, print-gated reward, permission to seed, cp4, 500 random
# plays -- data/, random/ and constant/ copied from it --, 200 training plays, every 25 plays 10 held-out and 10
# validation episodes). The code of commit fd71ba7 (the tree of /work/case-b13).
cd /work/case-b15
export PYTHONPATH=/work/case-b13/tree XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1" OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1
/work/main/.venv/bin/python -m agent.cli --log-level INFO reproduce case-b --seeds 5 --algos td3 --backend sbx --action structure --plays 200 --precollect 500 --eval-every 25 --eval-episodes 10 --select-episodes 10 --random-episodes 20 --jobs 2 --no-progress --reward '{"proximity_when": "printable"}' --lr 1e-4 --out /work/case-b15/td3_lr1e4 "$@"
