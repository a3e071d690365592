#!/bin/bash
# issue 30, case A variant: the plain SAC of a30_var_noreg (no mean penalty, the plain critic) for seeds 20-21 x 1500 plays, which a30_var_noreg never ran (code 965367d: the same learner as fcf4301 without the option); random plays and baselines copied from a30_var_noreg
cd /work/code/965367d
nice -n 2 /work/main/.venv/bin/python -m agent.cli reproduce case-a --local --seeds 2 --first-seed 20 --algos sac --backend sbx --plays 1500 --precollect 1000 --eval-every 250 \
  --eval-episodes 10 --random-episodes 10 --select-episodes 0 --best-constant --no-progress --jobs 2 --action structure --observe heights+tip \
  --config '{"initial_stacks": [2, 3], "initial_stack_blocks": [3, 5]}' --play-length 6 --reward 'tall' \
  --lr 1e-4 --gradient-steps-per-action 0.25 --ent-coef auto_0.01 --success-stack 11 --target-entropy -3 --out /work/runs/a30_var_plain >> /work/runs/a30_var_plain.log 2>&1
