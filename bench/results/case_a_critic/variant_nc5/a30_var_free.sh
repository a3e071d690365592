#!/bin/bash
# issue 30, case A variant: a30_var_nc5 (straight-down, five critics, the relative layer-normalised critic) WITHOUT the actor anchored on the tip (so no --mean-reg-offset; the plain --mean-reg 0.1): the aim learnt, not given by the frame; code 5e7d339; seeds 17-21 x 3000 plays; random plays and baselines of a30_var_nc5 copied
cd /work/code/5e7d339
nice -n 10 /work/main/.venv/bin/python -m agent.cli reproduce case-a --local --seeds 5 --first-seed 17 --algos sac --backend sbx --plays 3000 --precollect 1000 --eval-every 250 \
  --eval-episodes 10 --random-episodes 10 --select-episodes 0 --best-constant --no-progress --jobs 5 --action structure --straight-down --observe heights+tip \
  --config '{"initial_stacks": [2, 3], "initial_stack_blocks": [3, 5]}' --play-length 6 \
  --reward '{"growth_per_level": 0.35, "collapse_refund": true}' \
  --lr 1e-4 --gradient-steps-per-action 0.25 --ent-coef auto_0.01 --success-stack 11 --target-entropy -3 --mean-reg 0.1 --critic-layer-norm --critic-relative tip --n-critics 5 --out /work/runs/a30_var_free > /work/runs/a30_var_free.log 2>&1
