#!/bin/bash
# issue 30, case A: TD3 with the tall reward, success at 11 (pilot seed 18: 4.6 / 0.0 / 11.0 / 11.0 at 250..1000) grown to seeds 18-22 x 1000 plays (code c230878 via worktree cfd9bd9)
cd /work/code/cfd9bd9
/work/main/.venv/bin/python -m agent.cli reproduce case-a --local --seeds 5 --first-seed 18 --backend sbx --plays 1000 --precollect 1000 --eval-every 250 \
  --eval-episodes 10 --random-episodes 10 --select-episodes 0 --no-progress --jobs 2 --action structure --observe heights+tip \
  --reward '{"growth_per_level": 0.35, "collapse_refund": true}' --success-stack 11 --algos td3 --lr 1e-4 --out /work/runs/a30_td3 >> /work/runs/a30_td3_plan.log 2>&1
/work/runs/her_pilot.sh
