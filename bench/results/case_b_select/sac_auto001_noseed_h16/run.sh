#!/bin/bash
# SAC on heights16 WITHOUT permission to seed, the entropy coefficient learned from 0.01 (`--ent-coef auto_0.01`;
# the paper's SAC settings without seeding otherwise: gamma 0.99, batch 256, tau 0.005), checkpoint selection, the
# code of commit c16b114 (the tree of /work/case-b18: heights16 read off the mesh), its own 500 random plays.
cd /work/case-b20
export PYTHONPATH=/work/case-b18/tree XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1" OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1
/work/main/.venv/bin/python -m agent.cli --log-level INFO reproduce case-b --seeds 5 --algos sac --backend sbx --action structure --plays 200 --precollect 500 --eval-every 50 --eval-episodes 10 --select-episodes 10 --random-episodes 20 --jobs 2 --no-progress --reward '{"proximity_when": "printable"}' --config '{"seed_on_table": false, "encoder": "heights16"}' --ent-coef auto_0.01 --out /work/case-b20/sac_auto001_noseed_h16 "$@"
