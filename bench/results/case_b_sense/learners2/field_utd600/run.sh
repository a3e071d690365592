#!/bin/bash
# issue 30, case B no seeding: (1) field_utd with the print paid only inside the field (field_only), same seeds;
# (2) field_utd trained on from play 300 to 600 (the plan grown by plays). Code cfd9bd9.
cd /work/code/cfd9bd9
common=(reproduce case-b --local --seeds 5 --first-seed 50 --algos sac --backend sbx --precollect 300 --eval-every 50
  --eval-episodes 10 --random-episodes 20 --select-episodes 10 --best-constant --no-progress --jobs 2 --action structure
  --observe encoded+objects+last --ent-coef auto_0.01 --lr 1e-4 --gradient-steps-per-action 0.25 --config '{"encoder": "heights16", "seed_on_table": false}')
[ -d /work/runs/b30_field_utd600 ] || cp -a /work/runs/b30_field_utd /work/runs/b30_field_utd600
/work/main/.venv/bin/python -m agent.cli "${common[@]}" --plays 600 --reward '{"proximity_when": "printable"}' \
  --out /work/runs/b30_field_utd600 > /work/runs/b30_field_utd600.log 2>&1
