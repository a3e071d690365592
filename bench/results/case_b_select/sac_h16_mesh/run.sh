#!/bin/bash
# The plan of bench/results/case_b_select/sac_h16 (SAC, heights16, --ent-coef 0.01, permission to seed) again with
# the code of commit c16b114, whose heights16 reads the state mesh by a ray per column instead of the SDF (exact
# tops; no SDF per printed action). Its own 500 random plays and baselines, collected with the new reading.
cd /work/case-b18
export PYTHONPATH=/work/case-b18/tree XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1" OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1
/work/main/.venv/bin/python -m agent.cli --log-level INFO reproduce case-b --seeds 5 --algos sac --backend sbx --action structure --plays 200 --precollect 500 --eval-every 50 --eval-episodes 10 --select-episodes 10 --random-episodes 20 --jobs 2 --no-progress --reward '{"proximity_when": "printable"}' --config '{"encoder": "heights16"}' --ent-coef 0.01 --out /work/case-b18/sac_h16_mesh "$@"
