#!/bin/bash
# The plan of bench/results/case_b_select/seed_h16 (TD3, heights16, permission to seed, checkpoint selection, every
# 25 plays) again with the code of commit c16b114 (the tree of /work/case-b18: heights16 read off the mesh), the
# random plays of /work/case-b18 copied (data/, random/, constant/: the same env config), two jobs.
cd /work/case-b21
export PYTHONPATH=/work/case-b18/tree XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1" OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1
/work/main/.venv/bin/python -m agent.cli --log-level INFO reproduce case-b --seeds 5 --algos td3 --backend sbx --action structure --plays 200 --precollect 500 --eval-every 25 --eval-episodes 10 --select-episodes 10 --random-episodes 20 --jobs 2 --no-progress --reward '{"proximity_when": "printable"}' --config '{"encoder": "heights16"}' --out /work/case-b21/td3_h16_mesh "$@"
