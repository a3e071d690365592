#!/bin/bash
# issue 35: the anchored runs (anc, code fbbeafe) at 1000, retry (with the training canopies) and mean actions
while [ ! -f /work/runs/anc/sac_s4/at_1000/checkpoint/model.zip ]; do sleep 15; done
cd /work/main
B=bench/results/issue35_her
nice -n 3 .venv/bin/python bench/brief_learners.py --arm HER=/work/runs/anc/her_s{seed} --arm SAC=/work/runs/anc/sac_s{seed} --seeds 0-4 --at 1000 --briefs held_out:column,held_out:canopy,train:canopy --episodes 20 --pair HER,SAC --resample-on-fail --out $B/anc_at1000_resample.json 2>&1 | grep -v INFO > $B/anc_at1000_resample.md
nice -n 3 .venv/bin/python bench/brief_learners.py --arm HER=/work/runs/anc/her_s{seed} --arm SAC=/work/runs/anc/sac_s{seed} --seeds 0-4 --at 1000 --briefs held_out:column,held_out:canopy --episodes 20 --pair HER,SAC --out $B/anc_at1000_mean.json 2>&1 | grep -v INFO > $B/anc_at1000_mean.md
