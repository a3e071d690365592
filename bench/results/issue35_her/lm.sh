#!/bin/bash
# issue 35: HER + goal features + --goal-lack-map, gf_pilot's briefs (column-low, column-on-block, canopy-small), seeds 0-4 x 1000 plays (code 737a987); cv's phase 3 stopped when it starts and run after
R=/work/runs/lm
while [ ! -f /work/runs/cv/sac_s4/at_2000/checkpoint/model.zip ]; do sleep 5; done
pkill -f "^/bin/bash ./cv.sh"; sleep 1; pkill -f "run-dir /work/runs/cv/"; sleep 5
cd /work/code/737a987
run() { nice -n 5 /work/main/.venv/bin/python -m agent.cli train --env deepbuilder/PrintingGoalLocal-v0 --briefs column-low,column-on-block,canopy-small --goal-reward sparse --algo sac --plays 1000 --ent-coef auto_0.01 --lr 1e-4 --no-progress --goal-features --goal-lack-map --her --seed $1 --run-dir $R/her_s$1 > $R/her_s$1.log 2>&1; }
(run 0; run 2; run 4) &
(run 1; run 3) &
wait
for d in $R/her_s?; do mkdir -p $d/at_1000/checkpoint && cp $d/checkpoint/model.zip $d/at_1000/checkpoint/ && cp $d/run.json $d/at_1000/; done
