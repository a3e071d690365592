#!/bin/bash
# issue 35: planner demonstrations in the buffer (code 5af0cbe); as cv (goal features, sparse, SAC SB3, train:column,train:canopy incl. canopy-varied, seeds 0-4, 1000 plays), HER+demos vs SAC+demos
R=/work/runs/demo
cd /work/code/5af0cbe
nice -n 5 /work/main/.venv/bin/python -m agent.cli precollect --planner --env deepbuilder/PrintingGoalLocal-v0 --briefs train:column,train:canopy --goal-reward sparse --plays 400 --seed 200000 --out $R/demos400.npz > $R/demos400.log 2>&1
run() { nice -n 5 /work/main/.venv/bin/python -m agent.cli train --env deepbuilder/PrintingGoalLocal-v0 --briefs train:column,train:canopy --goal-reward sparse --algo sac --plays 1000 --ent-coef auto_0.01 --lr 1e-4 --no-progress --goal-features --buffer $R/demos400.npz --seed $1 --run-dir $R/$2_s$1 ${@:3} > $R/$2_s$1.log 2>&1; }
keep() { for d in $R/her_s? $R/sac_s?; do mkdir -p $d/at_$1/checkpoint && cp $d/checkpoint/model.zip $d/at_$1/checkpoint/ && cp $d/run.json $d/at_$1/; done; }
(run 0 her --her; run 1 sac; run 2 her --her; run 3 sac; run 4 her --her) &
(run 0 sac; run 1 her --her; run 2 sac; run 3 her --her; run 4 sac) &
wait; keep 1000
