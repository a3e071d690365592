#!/bin/bash
# SAC on heights16 with permission to seed and the entropy coefficient learned (SB3's `auto`, the paper's) from 0.01
# instead of 1.0 (`--ent-coef auto_0.01`): the plan of bench/results/case_b_select/sac_h16 otherwise, the code of
# commit c16b114 (the tree of /work/case-b18), the random plays of /work/case-b18 copied (data/, random/, constant/).
cd /work/case-b19
export PYTHONPATH=/work/case-b18/tree XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1" OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1
/work/main/.venv/bin/python -m agent.cli --log-level INFO reproduce case-b --seeds 5 --algos sac --backend sbx --action structure --plays 200 --precollect 500 --eval-every 50 --eval-episodes 10 --select-episodes 10 --random-episodes 20 --jobs 2 --no-progress --reward '{"proximity_when": "printable"}' --config '{"encoder": "heights16"}' --ent-coef auto_0.01 --out /work/case-b19/sac_auto001_h16 "$@"
