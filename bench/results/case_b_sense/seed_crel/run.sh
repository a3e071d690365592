#!/bin/bash
# issue 30, case B WITH seeding: the no-seeding plan that met its targets (learners3: SAC, heights16 + objects + last, lr 1e-4, replay ratio 0.25, --critic-relative objects) with seeding allowed and a print paid only for its share inside the field (field_only); code 5e7d339; 5 seeds x 300 plays, fresh random plays and baselines
cd /work/code/5e7d339
nice -n 10 /work/main/.venv/bin/python -m agent.cli reproduce case-b --local --seeds 5 --first-seed 50 --algos sac --backend sbx --plays 300 --precollect 300 --eval-every 50 \
  --eval-episodes 10 --random-episodes 20 --select-episodes 0 --best-constant --no-progress --jobs 2 --action structure \
  --observe encoded+objects+last --ent-coef auto_0.01 --lr 1e-4 --gradient-steps-per-action 0.25 --config '{"encoder": "heights16"}' \
  --reward '{"proximity_when": "printable", "field_only": true}' --critic-relative objects --out /work/runs/b30_seed_crel > /work/runs/b30_seed_crel.log 2>&1
