#!/bin/bash
# issue 35: HER vs no HER with the sparse goal reward, SAC (SB3), training briefs column + canopy, 1 seed x 300 plays, entropy from 0.01, lr 1e-4 (code ee17c9d)
cd /work/code/ee17c9d
run() { /work/main/.venv/bin/python -m agent.cli train --env deepbuilder/PrintingGoalLocal-v0 --briefs train:column,train:canopy --goal-reward sparse \
  --algo sac --plays 300 --ent-coef auto_0.01 --lr 1e-4 --no-progress --seed $1 --run-dir /work/runs/her_sparse/$2_s$1 ${@:3} > /work/runs/her_sparse/$2_s$1.log 2>&1; }
run 0 her --her & run 0 sac & wait
