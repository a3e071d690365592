#!/bin/bash
# issue 8: case A with the structure-relative pose action (--action structure), the paper reward, SAC (sbx), 5 seeds x 500 plays
# (started with --plays 1000; cut to 500 at play ~530 of seeds 0-1 to fit the session: reproduce.json edited, both seeds had their 500 checkpoint and evaluation)
cd /work/case-a-rel
export PYTHONPATH=/work/case-a-rel/tree XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1" OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1
exec /work/main/.venv/bin/python -m agent.cli reproduce case-a --backend sbx --seeds 5 --algos sac --jobs 1 --plays 500 --precollect 1000 --eval-every 250 --out /work/case-a-rel/sac --config '{"action_mode": "pose", "pose_height": "structure"}'
