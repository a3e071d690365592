#!/bin/bash
# case B, a diagnostic: SAC with a fixed entropy coefficient of 0.01 instead of auto, else /work/case-b5/run.sh's
# plan (structure action, print-gated reward, permission to seed), 100 training plays, from the same 500 random
# plays (data/, random/ and constant/ copied from /work/case-b5/printable). Does the action move with the state?
# Grown at 11:52 UTC from 100 to 200 plays (reproduce.json and the runs' run.json edited; they continue from their play-100 checkpoints).
cd /work/case-b7
export PYTHONPATH=/work/case-b7/tree XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1" OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1
/work/main/.venv/bin/python -m agent.cli --log-level INFO reproduce case-b --seeds 5 --algos sac --backend sbx --action structure --plays 200 --precollect 500 --eval-every 50 --eval-episodes 10 --random-episodes 20 --jobs 2 --no-progress --out /work/case-b7/ent --reward '{"proximity_when": "printable"}' --ent-coef 0.01 "$@"
