#!/bin/bash
# issue 30, case A variant: SAC with 2 gradient steps per action (8x the plan's 0.25; the critic gave the tip no value over the policy's aim), seed 17 x 1500 plays, the random plays of a30_var_noreg (code 1135e60)
cd /work/code/1135e60
nice -n 2 /work/main/.venv/bin/python -m agent.cli reproduce case-a --local --seeds 1 --first-seed 17 --algos sac --backend sbx --plays 1500 --precollect 1000 --eval-every 250 \
  --eval-episodes 10 --random-episodes 10 --select-episodes 0 --best-constant --no-progress --jobs 1 --action structure --observe heights+tip \
  --config '{"initial_stacks": [2, 3], "initial_stack_blocks": [3, 5]}' --play-length 6 --reward 'tall' \
  --lr 1e-4 --gradient-steps-per-action 2 --ent-coef auto_0.01 --success-stack 11 --target-entropy -3 --out /work/runs/a30_var_utd2 > /work/runs/a30_var_utd2.log 2>&1
