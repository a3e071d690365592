#!/bin/bash
# issue 30, case A: a30_sd (base_ln plan + --straight-down) with --n-critics 5, code 7d6256f; seeds 17-21 x 2000 plays; the random plays and baselines of a30_sd copied
cd /work/code/7d6256f
nice -n 10 /work/main/.venv/bin/python -m agent.cli reproduce case-a --local --seeds 5 --first-seed 17 --algos sac --backend sbx --plays 2000 --precollect 1000 --eval-every 250 \
  --eval-episodes 10 --random-episodes 10 --select-episodes 0 --best-constant --no-progress --jobs 5 --action structure --straight-down --observe heights+tip \
  --reward '{"growth_per_level": 0.35, "collapse_refund": true}' \
  --lr 1e-4 --gradient-steps-per-action 0.25 --ent-coef auto_0.01 --success-stack 11 --target-entropy -3 --mean-reg 0.1 --mean-reg-offset --critic-layer-norm --critic-relative tip --actor-relative tip --n-critics 5 --out /work/runs/a30_nc5 > /work/runs/a30_nc5.log 2>&1
