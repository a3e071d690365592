#!/bin/bash
# issue 35 pilot: HER + goal features with the nozzle kept straight down ({"max_tilt_deg": 0}), sparse reward, seeds 0-3 x 1000 plays (code 3d4767e)
cd /work/code/3d4767e
run() { nice -n 5 /work/main/.venv/bin/python -m agent.cli train --env deepbuilder/PrintingGoalLocal-v0 --briefs train:column,train:canopy --goal-reward sparse   --algo sac --plays 1000 --ent-coef auto_0.01 --lr 1e-4 --no-progress --goal-features --her --config '{"max_tilt_deg": 0}' --seed $1 --run-dir /work/runs/gf_pilot/notilt_s$1 > /work/runs/gf_pilot/notilt_s$1.log 2>&1; }
(run 0; run 2) & (run 1; run 3) & wait
