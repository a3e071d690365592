#!/bin/bash
# issue 30, case A base plan (one stack from the empty field, 20 drops, tall reward, mean penalty 0.1, relative critic; bench/results/case_a_critic/base/run.sh) with the actor anchored on the observed tip (--actor-relative tip), code 9174c4b; seeds 17-21 x grown in place from 1000 to 1500 plays (+ the best constant in the anchored frame)
cd /work/code/9174c4b
nice -n 10 /work/main/.venv/bin/python -m agent.cli reproduce case-a --local --seeds 5 --first-seed 17 --algos sac --backend sbx --plays 1500 --precollect 1000 --eval-every 250 \
  --eval-episodes 10 --random-episodes 10 --select-episodes 0 --best-constant --no-progress --jobs 2 --action structure --observe heights+tip \
  --reward '{"growth_per_level": 0.35, "collapse_refund": true}' \
  --lr 1e-4 --gradient-steps-per-action 0.25 --ent-coef auto_0.01 --success-stack 11 --target-entropy -3 --mean-reg 0.1 --critic-relative tip --actor-relative tip --out /work/runs/a30_arel1000 > /work/runs/a30_arel1500.log 2>&1
