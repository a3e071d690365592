#!/bin/bash
# issue 35: the demo runs at play N (at_N), resample-on-fail and mean actions (HEAD tree at the time)
N=$1
while [ ! -f /work/runs/demo/sac_s4/at_$N/checkpoint/model.zip ]; do sleep 15; done
cd /work/main
B=bench/results/issue35_her
for mode in resample mean; do
  extra=""; [ $mode = resample ] && extra="--resample-on-fail"
  nice .venv/bin/python bench/brief_learners.py --arm HER=/work/runs/demo/her_s{seed} --arm SAC=/work/runs/demo/sac_s{seed} --seeds 0-4 --at $N --briefs held_out:column,held_out:canopy --episodes 20 --pair HER,SAC $extra --out $B/demo_at${N}_$mode.json 2>&1 | grep -v INFO > $B/demo_at${N}_$mode.md
done
