#!/bin/bash
# case B: SAC with its entropy coefficient learned from 0.1 (--ent-coef auto_0.1) instead of from 1.0 (auto, the
# paper's), else /work/case-b5/run.sh's plan (structure action, print-gated reward, permission to seed, 200 training
# plays, 10 held-out episodes every 50 plays), from the same 500 random plays (data/, random/ and constant/ copied
# from /work/case-b5/printable). The code of 9cc9ae2 (+ the bench/RESULTS commits after it).
cd /work/case-b9
export PYTHONPATH=/work/case-b9/tree XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1" OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1
/work/main/.venv/bin/python -m agent.cli --log-level INFO reproduce case-b --seeds 5 --algos sac --backend sbx --action structure --plays 200 --precollect 500 --eval-every 50 --eval-episodes 10 --random-episodes 20 --jobs 2 --no-progress --out /work/case-b9/sac --reward '{"proximity_when": "printable"}' --ent-coef auto_0.1 "$@"
# Stopped at 13:13 UTC with sac_s0 and sac_s1 at 140 plays (evaluations at 0, 50, 100), to give TD3's plan the cores.
