#!/bin/bash
# issue 30, case A variant (2-3 stacks of 3-5 blocks standing, 6 drops, success at 11), tall reward, SAC with the critic given the drop's x, y relative to the observed tip (--critic-relative tip); seeds 17-21 x 1500 plays (code 965367d); random plays and baselines copied from a30_var_noreg (same env and reward)
cd /work/code/965367d
nice -n 2 /work/main/.venv/bin/python -m agent.cli reproduce case-a --local --seeds 5 --first-seed 17 --algos sac --backend sbx --plays 1500 --precollect 1000 --eval-every 250 \
  --eval-episodes 10 --random-episodes 10 --select-episodes 0 --best-constant --no-progress --jobs 2 --action structure --observe heights+tip \
  --config '{"initial_stacks": [2, 3], "initial_stack_blocks": [3, 5]}' --play-length 6 --reward 'tall' --critic-relative tip \
  --lr 1e-4 --gradient-steps-per-action 0.25 --ent-coef auto_0.01 --success-stack 11 --target-entropy -3 --out /work/runs/a30_var_crel >> /work/runs/a30_var_crel.log 2>&1
