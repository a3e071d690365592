#!/bin/bash
# issue 35: the lack-map HER runs at 1000 beside gf_pilot's HER at 1000 (same seeds, briefs, settings but the lack map), mean and resample-on-fail (HEAD tree)
while pgrep -f "^/bin/bash ./lm.sh" >/dev/null; do sleep 10; done
cd /work/main
B=bench/results/issue35_her
for mode in mean resample; do
  extra=""; [ $mode = resample ] && extra="--resample-on-fail"
  nice .venv/bin/python bench/brief_learners.py --arm LACKMAP=/work/runs/lm/her_s{seed} --arm HER=/work/runs/gf_pilot/her_s{seed} --seeds 0-4 --at 1000 --briefs held_out:column,held_out:canopy --episodes 20 --pair LACKMAP,HER $extra --out $B/lackmap_at1000_$mode.json 2>&1 | grep -v INFO > $B/lackmap_at1000_$mode.md
done
