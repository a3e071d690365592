#!/bin/bash
# issue 35: HER vs no HER, SAC (SB3), training briefs column + canopy, 1 seed x 300 plays, entropy from 0.01, lr 1e-4 (code 3318564)
cd /work/code/3318564
run() { /work/main/.venv/bin/python -m agent.cli train --env deepbuilder/PrintingGoalLocal-v0 --briefs train:column,train:canopy   --algo sac --plays 300 --ent-coef auto_0.01 --lr 1e-4 --no-progress --seed $1 --run-dir /work/runs/her/$2_s$1 ${@:3} > /work/runs/her/$2_s$1.log 2>&1; }
mkdir -p /work/runs/her
run 0 her --her & run 0 sac & wait
