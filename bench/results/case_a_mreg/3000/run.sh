#!/bin/bash
# issue 30, case A: the mean-reg 0.1 plan (a30_mreg_0.1, code d037c45 to play 1000) extended to 3000 plays on 58227f4
cd /work/code/58227f4
nice -n 2 /work/main/.venv/bin/python -m agent.cli reproduce case-a --local --seeds 5 --first-seed 17 --algos sac --backend sbx --plays 3000 --precollect 1000 --eval-every 250 \
  --eval-episodes 10 --random-episodes 10 --select-episodes 0 --best-constant --no-progress --jobs 2 --action structure --observe heights+tip \
  --reward '{"growth_per_level": 0.35, "collapse_refund": true}' \
  --lr 1e-4 --gradient-steps-per-action 0.25 --ent-coef auto_0.01 --success-stack 11 --target-entropy -3 --mean-reg 0.1 --out /work/runs/a30_mreg_0.1 > /work/runs/a30_mreg_3000.log 2>&1
