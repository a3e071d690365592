#!/bin/bash
# case B without permission to seed, SAC on heights16 with a fixed entropy coefficient 0.01 and checkpoint selection:
# the plan of bench/results/case_b_select/noseed_h16 (its random plays: data/, random/ and constant/ copied) with SAC
# (the paper's SAC settings without seeding: gamma 0.99, batch 256, tau 0.005), evaluated every 50 plays.
# The code of commit fd71ba7 (the tree of /work/case-b13).
cd /work/case-b17
export PYTHONPATH=/work/case-b13/tree XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1" OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1
/work/main/.venv/bin/python -m agent.cli --log-level INFO reproduce case-b --seeds 5 --algos sac --backend sbx --action structure --plays 200 --precollect 500 --eval-every 50 --eval-episodes 10 --select-episodes 10 --random-episodes 20 --jobs 2 --no-progress --reward '{"proximity_when": "printable"}' --config '{"seed_on_table": false, "encoder": "heights16"}' --ent-coef 0.01 --out /work/case-b17/sac_noseed_h16 "$@"
