#!/bin/bash
# issue 30, case A variant: a30_var_crel (the critic given the drop relative to the tip) with the mean penalty 0.1 as well; seeds 17-21 x 1500 plays (code ff0dd21); random plays and baselines copied from a30_var_noreg
cd /work/code/ff0dd21
nice -n 2 /work/main/.venv/bin/python -m agent.cli reproduce case-a --local --seeds 5 --first-seed 17 --algos sac --backend sbx --plays 1500 --precollect 1000 --eval-every 250 \
  --eval-episodes 10 --random-episodes 10 --select-episodes 0 --best-constant --no-progress --jobs 2 --action structure --observe heights+tip \
  --config '{"initial_stacks": [2, 3], "initial_stack_blocks": [3, 5]}' --play-length 6 --reward 'tall' --critic-relative tip --mean-reg 0.1 \
  --lr 1e-4 --gradient-steps-per-action 0.25 --ent-coef auto_0.01 --success-stack 11 --target-entropy -3 --out /work/runs/a30_var_crel_mreg >> /work/runs/a30_var_crel_mreg.log 2>&1
