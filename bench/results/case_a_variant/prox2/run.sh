#!/bin/bash
# issue 30, case A variant: a strong proximity term (prox_max 1.0 over 4.5-12 cm, the tall preset otherwise), SAC seed 17 x 1500 plays, its own 1000 random plays (code 1135e60)
# the baselines (best_constant, constant, oracle, random) copied from a30_var_noreg (the tall reward; their final stacks do not depend on the reward)
cd /work/code/1135e60
nice -n 2 /work/main/.venv/bin/python -m agent.cli reproduce case-a --local --seeds 1 --first-seed 17 --algos sac --backend sbx --plays 1500 --precollect 1000 --eval-every 250 \
  --eval-episodes 10 --random-episodes 10 --select-episodes 0 --best-constant --no-progress --jobs 1 --action structure --observe heights+tip \
  --config '{"initial_stacks": [2, 3], "initial_stack_blocks": [3, 5]}' --play-length 6 --reward '{"preset": "tall", "prox_max": 1.0, "prox_d_min": 0.045, "prox_d_max": 0.12}' \
  --lr 1e-4 --gradient-steps-per-action 0.25 --ent-coef auto_0.01 --success-stack 11 --target-entropy -3 --out /work/runs/a30_var_prox2 > /work/runs/a30_var_prox2.log 2>&1
