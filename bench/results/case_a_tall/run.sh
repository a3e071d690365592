#!/bin/bash
# issue 30, case A: the pilot a30_tall_t3 (seed 17, 1000 plays) grown to 5 seeds (17-21) x 1000 plays (code cfd9bd9:
# the plan grows by seeds and plays; case A unchanged since 301e046)
cd /work/code/cfd9bd9
/work/main/.venv/bin/python -m agent.cli reproduce case-a --local --seeds 5 --first-seed 17 --algos sac --backend sbx --plays ${PLAYS:-1000} --precollect 1000 --eval-every 250 \
  --eval-episodes 10 --random-episodes 10 --select-episodes 0 --best-constant --no-progress --jobs 2 --action structure --observe heights+tip \
  --reward '{"growth_per_level": 0.35, "collapse_refund": true}' \
  --lr 1e-4 --gradient-steps-per-action 0.25 --ent-coef auto_0.01 --success-stack 11 --target-entropy -3 --out /work/runs/a30_tall_t3 >> /work/runs/a30_plan.log 2>&1
