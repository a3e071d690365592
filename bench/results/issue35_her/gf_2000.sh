#!/bin/bash
# issue 35: the 10 runs of gf_pilot (HER and SAC with --goal-features, seeds 0-4) kept at 1000 (at_1000) and trained on to 2000 plays; a plain-HER ablation (no goal features) seed 0 x 1000 plays (code 90a5646)
while pgrep -f gf_main.sh >/dev/null; do sleep 10; done
R=/work/runs/gf_pilot
for d in $R/her_s? $R/sac_s?; do
  mkdir -p $d/at_1000/checkpoint && cp $d/checkpoint/model.zip $d/at_1000/checkpoint/ && cp $d/run.json $d/at_1000/
done
cd /work/code/90a5646
more() { nice -n 5 /work/main/.venv/bin/python -m agent.cli train --resume --run-dir $R/$1 --plays 2000 --no-progress >> $R/$1.log 2>&1; }
plain() { nice -n 5 /work/main/.venv/bin/python -m agent.cli train --env deepbuilder/PrintingGoalLocal-v0 --briefs train:column,train:canopy --goal-reward sparse \
  --algo sac --plays 1000 --ent-coef auto_0.01 --lr 1e-4 --no-progress --seed $1 --run-dir $R/plainher_s$1 --her > $R/plainher_s$1.log 2>&1; }
(more her_s0; more sac_s1; more her_s2; more sac_s3; more her_s4; plain 0) &
(more sac_s0; more her_s1; more sac_s2; more her_s3; more sac_s4) &
wait
