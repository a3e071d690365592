#!/bin/bash
# issue 35: as gf_pilot (goal features, sparse, SAC SB3, HER vs not, seeds 0-4) but train:canopy now with canopy-varied (code d437d1b); kept at 1000 and 2000, on to 3000
while pgrep -f gf_3000b.sh >/dev/null; do sleep 10; done
R=/work/runs/cv
cd /work/code/d437d1b
run() { nice -n 5 /work/main/.venv/bin/python -m agent.cli train --env deepbuilder/PrintingGoalLocal-v0 --briefs train:column,train:canopy --goal-reward sparse --algo sac --plays 1000 --ent-coef auto_0.01 --lr 1e-4 --no-progress --goal-features --seed $1 --run-dir $R/$2_s$1 ${@:3} > $R/$2_s$1.log 2>&1; }
more() { nice -n 5 /work/main/.venv/bin/python -m agent.cli train --resume --run-dir $R/$1 --plays $2 --no-progress >> $R/$1.log 2>&1; }
keep() { for d in $R/her_s? $R/sac_s?; do mkdir -p $d/at_$1/checkpoint && cp $d/checkpoint/model.zip $d/at_$1/checkpoint/ && cp $d/run.json $d/at_$1/; done; }
(run 0 her --her; run 1 sac; run 2 her --her; run 3 sac; run 4 her --her) &
(run 0 sac; run 1 her --her; run 2 sac; run 3 her --her; run 4 sac) &
wait; keep 1000
for P in 2000 3000; do
  (more her_s0 $P; more sac_s1 $P; more her_s2 $P; more sac_s3 $P; more her_s4 $P) &
  (more sac_s0 $P; more her_s1 $P; more sac_s2 $P; more her_s3 $P; more sac_s4 $P) &
  wait; keep $P
done
