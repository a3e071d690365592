#!/bin/bash
# issue 30, case A: stop 46's layer-norm plan (base_ln) with the critic's 3-step targets (--n-step 3), code 43b43ea; seeds 17-21, all five at once; the random plays and baselines of a30_ln copied
cd /work/code/43b43ea
nice -n 10 /work/main/.venv/bin/python -m agent.cli reproduce case-a --local --seeds 5 --first-seed 17 --algos sac --backend sbx --plays 1500 --precollect 1000 --eval-every 250 \
  --eval-episodes 10 --random-episodes 10 --select-episodes 0 --best-constant --no-progress --jobs 5 --action structure --observe heights+tip \
  --reward '{"growth_per_level": 0.35, "collapse_refund": true}' \
  --lr 1e-4 --gradient-steps-per-action 0.25 --ent-coef auto_0.01 --success-stack 11 --target-entropy -3 --mean-reg 0.1 --mean-reg-offset --critic-layer-norm --critic-relative tip --actor-relative tip --n-step 3 --out /work/runs/a30_ns3 > /work/runs/a30_ns3.log 2>&1
