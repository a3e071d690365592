#!/bin/bash
# issue 30, case A: a30_nc5 grown in place from 2000 to 3000 plays (the same code, 7d6256f)
cd /work/code/7d6256f
nice -n 10 /work/main/.venv/bin/python -m agent.cli reproduce case-a --local --seeds 5 --first-seed 17 --algos sac --backend sbx --plays 3000 --precollect 1000 --eval-every 250 \
  --eval-episodes 10 --random-episodes 10 --select-episodes 0 --best-constant --no-progress --jobs 5 --action structure --straight-down --observe heights+tip \
  --reward '{"growth_per_level": 0.35, "collapse_refund": true}' \
  --lr 1e-4 --gradient-steps-per-action 0.25 --ent-coef auto_0.01 --success-stack 11 --target-entropy -3 --mean-reg 0.1 --mean-reg-offset --critic-layer-norm --critic-relative tip --actor-relative tip --n-critics 5 --out /work/runs/a30_nc5 > /work/runs/a30_nc5_3000.log 2>&1
