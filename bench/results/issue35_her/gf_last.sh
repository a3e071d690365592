#!/bin/bash
# issue 35: goal features with the objects and the last action's outcome in the observation (--observe encoded+objects+last), sparse reward, SAC (SB3), seeds from $1 (code 90a5646)
cd /work/code/90a5646
run() { nice -n 5 /work/main/.venv/bin/python -m agent.cli train --env deepbuilder/PrintingGoalLocal-v0 --briefs train:column,train:canopy --goal-reward sparse   --algo sac --plays 1000 --ent-coef auto_0.01 --lr 1e-4 --no-progress --goal-features --observe encoded+objects+last --seed $1 --run-dir /work/runs/gf_pilot/last$2_s$1 ${@:3} > /work/runs/gf_pilot/last$2_s$1.log 2>&1; }
case "$1" in
  pilot) run 0 her --her ;;
  *) (run 0 sac; run 1 her --her; run 2 sac; run 3 her --her; run 4 sac) & (run 1 sac; run 2 her --her; run 3 sac; run 4 her --her) & wait ;;
esac
