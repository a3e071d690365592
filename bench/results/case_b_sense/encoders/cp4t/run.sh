#!/bin/bash
# issues 30 + 34: case B without seeding, the field_utd plan (learners2/field_utd: seeds 50-54 x 300 plays) with the cp4t observation instead of heights16 (code 9ecbe91)
cd /work/code/9ecbe91
/work/main/.venv/bin/python -m agent.cli reproduce case-b --local --seeds 5 --first-seed 50 --algos sac --backend sbx --plays 300 --precollect 300 --eval-every 50 \
  --eval-episodes 10 --random-episodes 20 --select-episodes 10 --best-constant --no-progress --jobs 1 --action structure \
  --observe encoded+objects+last --ent-coef auto_0.01 --lr 1e-4 --gradient-steps-per-action 0.25 --config '{"encoder": "cp4t", "seed_on_table": false}' \
  --reward '{"proximity_when": "printable"}' --out /work/runs/b30_enc_cp4t > /work/runs/b30_enc_cp4t.log 2>&1
