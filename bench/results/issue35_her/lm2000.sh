#!/bin/bash
# issue 35: the lack-map HER runs trained on to 2000 plays (code 737a987), then scored beside gf_pilot's HER at 2000 (HEAD tree)
R=/work/runs/lm
cd /work/code/737a987
more() { nice -n 5 /work/main/.venv/bin/python -m agent.cli train --resume --run-dir $R/$1 --plays 2000 --no-progress >> $R/$1.log 2>&1; }
(more her_s0; more her_s2; more her_s4) &
(more her_s1; more her_s3) &
wait
for d in $R/her_s?; do mkdir -p $d/at_2000/checkpoint && cp $d/checkpoint/model.zip $d/at_2000/checkpoint/ && cp $d/run.json $d/at_2000/; done
cd /work/main
B=bench/results/issue35_her
for mode in resample mean; do
  extra=""; [ $mode = resample ] && extra="--resample-on-fail"
  nice .venv/bin/python bench/brief_learners.py --arm LACKMAP=/work/runs/lm/her_s{seed} --arm HER=/work/runs/gf_pilot/her_s{seed} --seeds 0-4 --at 2000 --briefs held_out:column,held_out:canopy --episodes 20 --pair LACKMAP,HER $extra --out $B/lackmap_at2000_$mode.json 2>&1 | grep -v INFO > $B/lackmap_at2000_$mode.md
done
