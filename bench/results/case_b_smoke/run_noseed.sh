#!/bin/bash
# case B smoke learning run 2 (issue 10): SAC (sbx), pose action, WITHOUT permission to seed, one seed
set -e
cd /work/case-b
export PYTHONPATH=/work/case-b/tree XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1" OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1
PY=/work/main/.venv/bin/python
CFG='{"action_mode": "pose", "encoder": "cp4", "seed_on_table": false}'
$PY -m agent.cli --log-level WARNING precollect --case b --local --plays 100 --n-envs 1 --out data/random_100_noseed.npz --config "$CFG" --no-progress --seed 0
$PY -m agent.cli --log-level WARNING train --case b --local --backend sbx --algo sac --plays 500 --buffer data/random_100_noseed.npz --run-dir runs/sac-pose-noseed-s0 --config "$CFG" --seed 0 --no-progress --checkpoint-every 100
$PY -m agent.cli --log-level WARNING eval runs/sac-pose-noseed-s0 --episodes 20 --seed 100000 --stochastic --out runs/sac-pose-noseed-s0/eval_stochastic.json
$PY -m agent.cli --log-level WARNING eval runs/sac-pose-noseed-s0 --episodes 20 --seed 100000 --out runs/sac-pose-noseed-s0/eval.json
$PY -m agent.cli --log-level WARNING eval --random --case b --local --config "$CFG" --episodes 20 --seed 100000 --out runs/random-noseed-eval.json
