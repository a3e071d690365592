#!/bin/bash
# issue 30, case B WITH seeding: the no-seeding learner's settings (objects + last, lr 1e-4, replay ratio 0.25), 5 seeds x 300 plays (code c230878 via worktree cfd9bd9)
cd /work/code/cfd9bd9
/work/main/.venv/bin/python -m agent.cli reproduce case-b --local --seeds 5 --first-seed 50 --algos sac --backend sbx --plays 300 --precollect 300 --eval-every 50 \
  --eval-episodes 10 --random-episodes 20 --select-episodes 0 --best-constant --no-progress --jobs 2 --action structure \
  --observe encoded+objects+last --ent-coef auto_0.01 --lr 1e-4 --gradient-steps-per-action 0.25 --config '{"encoder": "heights16"}' \
  --reward '{"proximity_when": "printable"}' --out /work/runs/b30_seed2 > /work/runs/b30_seed2.log 2>&1
