#!/bin/bash
# issue 8: case A with the structure-relative pose action, the paper reward, TD3 (sbx), 5 seeds x 500 plays;
# reuses the random plays of case_a_structure (its data/, random/ and constant/ copied into the folder first)
cd /work/case-a-rel
export PYTHONPATH=/work/case-a-rel/tree XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1" OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1
exec /work/main/.venv/bin/python -m agent.cli reproduce case-a --backend sbx --seeds 5 --algos td3 --jobs 2 --plays 500 --precollect 1000 --eval-every 250 --out /work/case-a-rel/td3 --config '{"action_mode": "pose", "pose_height": "structure"}'
