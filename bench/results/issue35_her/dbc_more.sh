#!/bin/bash
# issue 35: the dbc runs trained on to 2000 (code 40e30ea), kept at 2000
R=/work/runs/dbc
cd /work/code/40e30ea
more() { nice -n 5 /work/main/.venv/bin/python -m agent.cli train --resume --run-dir $R/$1 --plays $2 --no-progress >> $R/$1.log 2>&1; }
keep() { for d in $R/her_s? $R/sac_s?; do mkdir -p $d/at_$1/checkpoint && cp $d/checkpoint/model.zip $d/at_$1/checkpoint/ && cp $d/run.json $d/at_$1/; done; }
P=2000
(more her_s0 $P; more sac_s1 $P; more her_s2 $P; more sac_s3 $P; more her_s4 $P) &
(more sac_s0 $P; more her_s1 $P; more sac_s2 $P; more her_s3 $P; more sac_s4 $P) &
wait; keep $P
cd /work/main
B=bench/results/issue35_her
nice .venv/bin/python bench/brief_learners.py --arm HER=/work/runs/dbc/her_s{seed} --arm SAC=/work/runs/dbc/sac_s{seed} --seeds 0-4 --at 2000 --briefs held_out:column,held_out:canopy --episodes 20 --pair HER,SAC --resample-on-fail --out $B/dbc_at2000_resample.json 2>&1 | grep -v INFO > $B/dbc_at2000_resample.md &
nice .venv/bin/python bench/brief_learners.py --arm HER=/work/runs/dbc/her_s{seed} --arm SAC=/work/runs/dbc/sac_s{seed} --seeds 0-4 --at 2000 --briefs held_out:column,held_out:canopy --episodes 20 --pair HER,SAC --out $B/dbc_at2000_mean.json 2>&1 | grep -v INFO > $B/dbc_at2000_mean.md &
wait
