#!/bin/bash
# issue 35: HER with the planned plays cloned at coefficient 100 (code 40e30ea), seeds 0-4, 1000 plays; scored with the retry
R=/work/runs/dbc100
cd /work/code/40e30ea
run() { nice -n 5 /work/main/.venv/bin/python -m agent.cli train --env deepbuilder/PrintingGoalLocal-v0 --briefs train:column,train:canopy --goal-reward sparse --algo sac --plays 1000 --ent-coef auto_0.01 --lr 1e-4 --no-progress --goal-features --buffer /work/runs/demo/demos400.npz --demo-bc 100 --her --seed $1 --run-dir $R/her_s$1 > $R/her_s$1.log 2>&1; }
(run 0; run 2; run 4) &
(run 1; run 3) &
wait
cd /work/main
B=bench/results/issue35_her
nice .venv/bin/python bench/brief_learners.py --arm BC100=/work/runs/dbc100/her_s{seed} --arm BC10=/work/runs/dbc/her_s{seed}/at_1000 --seeds 0-4 --briefs held_out:column,held_out:canopy --episodes 20 --pair BC100,BC10 --resample-on-fail --out $B/dbc100_at1000_resample.json 2>&1 | grep -v INFO > $B/dbc100_at1000_resample.md
