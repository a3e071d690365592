#!/bin/bash
# issue 35: the gf_pilot runs at 3000 plays (their last checkpoint), the mean actions and the resample-on-fail reading (HEAD tree)
while pgrep -f gf_3000b.sh >/dev/null; do sleep 10; done
cd /work/main
B=bench/results/issue35_her
nice .venv/bin/python bench/brief_learners.py --arm HER=/work/runs/gf_pilot/her_s{seed} --arm SAC=/work/runs/gf_pilot/sac_s{seed} --seeds 0-4 --briefs held_out:column,held_out:canopy --episodes 20 --pair HER,SAC --out $B/at3000.json 2>&1 | grep -v INFO > $B/at3000.md
nice .venv/bin/python bench/brief_learners.py --arm HER=/work/runs/gf_pilot/her_s{seed} --arm SAC=/work/runs/gf_pilot/sac_s{seed} --seeds 0-4 --briefs held_out:column,held_out:canopy --episodes 20 --pair HER,SAC --resample-on-fail --out $B/at3000_resample.json 2>&1 | grep -v INFO > $B/at3000_resample.md
