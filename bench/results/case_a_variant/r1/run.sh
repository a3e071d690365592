#!/bin/bash
# issue 30, case A variant (2-3 stacks of 3-5 blocks standing, 6 drops, success at 11), tall reward, SAC (no mean penalty), replay ratio 1; seeds 17-21 x 3000 plays (code fcf4301)
cd /work/code/fcf4301
/work/main/.venv/bin/python -m agent.cli reproduce case-a --local --seeds 5 --first-seed 17 --algos sac --backend sbx --plays 3000 --precollect 1000 --eval-every 500 \
  --eval-episodes 10 --random-episodes 10 --select-episodes 0 --best-constant --no-progress --jobs 2 --action structure --observe heights+tip \
  --config '{"initial_stacks": [2, 3], "initial_stack_blocks": [3, 5]}' --play-length 6 --reward tall \
  --lr 1e-4 --gradient-steps-per-action 1 --ent-coef auto_0.01 --success-stack 11 --target-entropy -3 --out /work/runs/a30_var_r1 >> /work/runs/a30_var_r1.log 2>&1
