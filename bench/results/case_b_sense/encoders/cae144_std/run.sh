#!/bin/bash
# issues 30 + 34: case B without seeding, the field_utd plan (seeds 50-54 x 300 plays) on the cae144 observation, its latent standardised (code 1135e60)
# the baselines (best_constant, constant, oracle) copied from the raw-latent plan /work/runs/b30_enc_cae144 (code 9ecbe91; they do not read the observation); random plays, SAC and random baseline run here
cd /work/code/1135e60
/work/main/.venv/bin/python -m agent.cli reproduce case-b --local --seeds 5 --first-seed 50 --algos sac --backend sbx --plays 300 --precollect 300 --eval-every 50 \
  --eval-episodes 10 --random-episodes 20 --select-episodes 10 --best-constant --no-progress --jobs 1 --action structure \
  --observe encoded+objects+last --ent-coef auto_0.01 --lr 1e-4 --gradient-steps-per-action 0.25 --config '{"encoder": "cae144", "seed_on_table": false}' \
  --reward '{"proximity_when": "printable"}' --out /work/runs/b30_enc_cae144s > /work/runs/b30_enc_cae144s.log 2>&1
