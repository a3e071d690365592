#!/bin/bash
# case B without permission to seed, TD3 with checkpoint selection, the observation heights16 (the structure's
# height field on 16 x 16 cells, not the paper's: can a policy print on the blocks when it sees where they are?).
# Structure action, print-gated reward, 500 random plays, 200 training plays, every 25 plays 10 held-out and 10
# validation episodes. The code of commit fd71ba7.
cd /work/case-b13
export PYTHONPATH=/work/case-b13/tree XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1" OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1
/work/main/.venv/bin/python -m agent.cli --log-level INFO reproduce case-b --seeds 5 --algos td3 --backend sbx --action structure --plays 200 --precollect 500 --eval-every 25 --eval-episodes 10 --select-episodes 10 --random-episodes 20 --jobs 1 --no-progress --reward '{"proximity_when": "printable"}' --config '{"seed_on_table": false, "encoder": "heights16"}' --out /work/case-b13/noseed_h16 "$@"
