#!/bin/bash
# issue 35: the actor in the goal's frame (--goal-anchor, code fbbeafe) with the planned plays cloned (--demo-bc 10); as dbc.sh (cv settings, seeds 0-4, 1000 plays), HER vs SAC
while [ ! -f /work/runs/demo/demos400.npz ] || pgrep -f "agent.cli precollect" >/dev/null; do sleep 10; done
R=/work/runs/anc
mkdir -p $R
cd /work/code/fbbeafe
run() { nice -n 5 /work/main/.venv/bin/python -m agent.cli train --env deepbuilder/PrintingGoalLocal-v0 --briefs train:column,train:canopy --goal-reward sparse --algo sac --plays 1000 --ent-coef auto_0.01 --lr 1e-4 --no-progress --goal-features --goal-anchor --buffer /work/runs/demo/demos400.npz --demo-bc 10 --seed $1 --run-dir $R/$2_s$1 ${@:3} > $R/$2_s$1.log 2>&1; }
keep() { for d in $R/her_s? $R/sac_s?; do mkdir -p $d/at_$1/checkpoint && cp $d/checkpoint/model.zip $d/at_$1/checkpoint/ && cp $d/run.json $d/at_$1/; done; }
(run 0 her --her; run 1 sac; run 2 her --her; run 3 sac; run 4 her --her) &
(run 0 sac; run 1 her --her; run 2 sac; run 3 her --her; run 4 sac) &
wait; keep 1000
