#!/bin/bash
# issue 35: stop 45's anchored, cloned runs (anc: --goal-anchor --demo-bc 10, seeds 0-4, HER and SAC) resumed from 1000 to 2000, then 3000 plays (code cc98f7a)
R=/work/runs/anc2
cd /work/code/cc98f7a
run() { nice -n 5 /work/main/.venv/bin/python -m agent.cli train --resume --run-dir $R/$1 --plays $2 --no-progress > $R/$1_$2.log 2>&1; mkdir -p $R/$1/at_$2/checkpoint && cp $R/$1/checkpoint/model.zip $R/$1/at_$2/checkpoint/ && cp $R/$1/run.json $R/$1/at_$2/; }
for P in 2000 3000; do
(run her_s0 $P; run sac_s1 $P; run her_s2 $P; run sac_s3 $P; run her_s4 $P) &
(run sac_s0 $P; run her_s1 $P; run sac_s2 $P; run her_s3 $P; run sac_s4 $P) &
wait
done
