#!/bin/bash
# issue 30, case A base plan with the anchored actor (base_arel) and the mean penalty on the offset (--mean-reg-offset), code cb2f33d; seeds 17-21 x 2000 plays (grown to 3000 later in place); the random plays and baselines of a30_arel copied
cd /work/code/cb2f33d
nice -n 10 /work/main/.venv/bin/python -m agent.cli reproduce case-a --local --seeds 5 --first-seed 17 --algos sac --backend sbx --plays 2000 --precollect 1000 --eval-every 250 \
  --eval-episodes 10 --random-episodes 10 --select-episodes 0 --best-constant --no-progress --jobs 2 --action structure --observe heights+tip \
  --reward '{"growth_per_level": 0.35, "collapse_refund": true}' \
  --lr 1e-4 --gradient-steps-per-action 0.25 --ent-coef auto_0.01 --success-stack 11 --target-entropy -3 --mean-reg 0.1 --mean-reg-offset --critic-relative tip --actor-relative tip --out /work/runs/a30_off > /work/runs/a30_off.log 2>&1
