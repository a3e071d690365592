#!/bin/bash
# issue 30: b30_field_crel (the relative critic, 5 seeds x 300 plays) copied and grown to 600 plays from its checkpoints (code ff0dd21)
cd /work/code/ff0dd21
nice -n 2 /work/main/.venv/bin/python -m agent.cli reproduce case-b --local --seeds 5 --first-seed 50 --algos sac --backend sbx --plays 600 --precollect 300 --eval-every 50 \
  --eval-episodes 10 --random-episodes 20 --select-episodes 10 --best-constant --no-progress --jobs 2 --action structure \
  --observe encoded+objects+last --ent-coef auto_0.01 --lr 1e-4 --gradient-steps-per-action 0.25 --config '{"encoder": "heights16", "seed_on_table": false}' \
  --reward '{"proximity_when": "printable"}' --critic-relative objects --out /work/runs/b30_field_crel600 > /work/runs/b30_field_crel600.log 2>&1
