#!/bin/bash
# issue 30, case A base plan of base_ln (anchored actor, offset penalty, layer-normalised relative critic) with --straight-down (x, y, clearance; lean and yaw 0), code d51963c; seeds 17-21 x 2000 plays, all five at once; fresh random plays (3-value actions)
cd /work/code/d51963c
nice -n 10 /work/main/.venv/bin/python -m agent.cli reproduce case-a --local --seeds 5 --first-seed 17 --algos sac --backend sbx --plays 2000 --precollect 1000 --eval-every 250 \
  --eval-episodes 10 --random-episodes 10 --select-episodes 0 --best-constant --no-progress --jobs 5 --action structure --straight-down --observe heights+tip \
  --reward '{"growth_per_level": 0.35, "collapse_refund": true}' \
  --lr 1e-4 --gradient-steps-per-action 0.25 --ent-coef auto_0.01 --success-stack 11 --target-entropy -3 --mean-reg 0.1 --mean-reg-offset --critic-layer-norm --critic-relative tip --actor-relative tip --out /work/runs/a30_sd > /work/runs/a30_sd.log 2>&1
