#!/bin/bash
# issue 35 pilot: goal features, sparse reward, SAC (SB3), train:column,train:canopy, 1 seed x 1000 plays, HER vs not (code 90a5646)
cd /work/code/90a5646
run() { nice -n 5 /work/main/.venv/bin/python -m agent.cli train --env deepbuilder/PrintingGoalLocal-v0 --briefs train:column,train:canopy --goal-reward sparse   --algo sac --plays 1000 --ent-coef auto_0.01 --lr 1e-4 --no-progress --goal-features --seed $1 --run-dir /work/runs/gf_pilot/$2_s$1 ${@:3} > /work/runs/gf_pilot/$2_s$1.log 2>&1; }
run 0 her --her & run 0 sac & wait
