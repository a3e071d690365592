#!/bin/bash
# issue 30, case A: the tall plan (bench/results/case_a_tall/run.sh, seeds 17-21 x 1000 plays) with SAC's pre-tanh mean penalty 0.001 (code d037c45)
cd /work/code/d037c45
/work/main/.venv/bin/python -m agent.cli reproduce case-a --local --seeds 5 --first-seed 17 --algos sac --backend sbx --plays 1000 --precollect 1000 --eval-every 250 \
  --eval-episodes 10 --random-episodes 10 --select-episodes 0 --best-constant --no-progress --jobs 1 --action structure --observe heights+tip \
  --reward '{"growth_per_level": 0.35, "collapse_refund": true}' \
  --lr 1e-4 --gradient-steps-per-action 0.25 --ent-coef auto_0.01 --success-stack 11 --target-entropy -3 --mean-reg 0.001 --out /work/runs/a30_mreg_0.001 > /work/runs/a30_mreg_0.001.log 2>&1
