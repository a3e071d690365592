#!/bin/bash
# issue 30, case A: the tall plan with the mean penalty 0.1 (a30_mreg_0.1, seeds 17-21 x 1000 plays) with the critic given the drop's x, y relative to the observed tip (--critic-relative tip), code ff0dd21; random plays and baselines copied from a30_mreg_0.1
cd /work/code/ff0dd21
nice -n 2 /work/main/.venv/bin/python -m agent.cli reproduce case-a --local --seeds 5 --first-seed 17 --algos sac --backend sbx --plays 1000 --precollect 1000 --eval-every 250 \
  --eval-episodes 10 --random-episodes 10 --select-episodes 0 --best-constant --no-progress --jobs 2 --action structure --observe heights+tip \
  --reward '{"growth_per_level": 0.35, "collapse_refund": true}' \
  --lr 1e-4 --gradient-steps-per-action 0.25 --ent-coef auto_0.01 --success-stack 11 --target-entropy -3 --mean-reg 0.1 --critic-relative tip --out /work/runs/a30_mreg_crel > /work/runs/a30_mreg_crel.log 2>&1
