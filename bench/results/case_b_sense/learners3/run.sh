#!/bin/bash
# issue 30: the field plan (b30_field_utd: SAC, heights16 + objects + last, lr 1e-4, replay ratio 0.25, 5 seeds x 300 plays) with the critic given the print's x, y relative to each block's top and the tallest top (--critic-relative objects), code ff0dd21; random plays and baselines copied from b30_field_utd
while pgrep -f "a30_var_crel_mreg.sh" > /dev/null; do sleep 20; done
cd /work/code/ff0dd21
nice -n 2 /work/main/.venv/bin/python -m agent.cli reproduce case-b --local --seeds 5 --first-seed 50 --algos sac --backend sbx --plays 300 --precollect 300 --eval-every 50 \
  --eval-episodes 10 --random-episodes 20 --select-episodes 10 --best-constant --no-progress --jobs 2 --action structure \
  --observe encoded+objects+last --ent-coef auto_0.01 --lr 1e-4 --gradient-steps-per-action 0.25 --config '{"encoder": "heights16", "seed_on_table": false}' \
  --reward '{"proximity_when": "printable"}' --critic-relative objects --out /work/runs/b30_field_crel > /work/runs/b30_field_crel.log 2>&1
