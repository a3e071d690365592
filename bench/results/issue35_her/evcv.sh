#!/bin/bash
# issue 35: the cv runs at play N (at_N), mean actions and resample-on-fail (HEAD tree)
N=$1
while [ ! -f /work/runs/cv/sac_s4/at_$N/checkpoint/model.zip ]; do sleep 15; done
cd /work/main
B=bench/results/issue35_her
for mode in mean resample; do
  extra=""; [ $mode = resample ] && extra="--resample-on-fail"
  nice .venv/bin/python bench/brief_learners.py --arm HER=/work/runs/cv/her_s{seed} --arm SAC=/work/runs/cv/sac_s{seed} --seeds 0-4 --at $N --briefs held_out:column,held_out:canopy --episodes 20 --pair HER,SAC $extra --out $B/cv_at${N}_$mode.json 2>&1 | grep -v INFO > $B/cv_at${N}_$mode.md
done
