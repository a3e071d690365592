#!/bin/bash
# case A, the paper's settings but SAC's entropy coefficient fixed at 0.05 (issue 8's lead), seed 0, 1000 plays,
# the same tree, random plays and evaluation as /work/case-a/sbx
cd /work/case-a-ent
export PYTHONPATH=/work/case-a-ent/tree XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1" OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 DEEPBUILDER_SAC_ENT_COEF=0.05
exec /work/main/.venv/bin/python -m agent.cli reproduce case-a --backend sbx --seeds 1 --algos sac --jobs 1 --plays 1000 --out /work/case-a-ent/sac
