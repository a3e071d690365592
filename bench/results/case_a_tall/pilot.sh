#!/bin/bash
# issue 30, case A: with the net reward the learner settles on 3-block stacks and spreads the rest (training
# return 6.1 = the "low" script's); the growth per level + refund makes a tall stack pay 30 vs low's 8 (noise
# study). seed 17, 1000 plays, lr 1e-4, replay ratio 0.25, success at 11, ent auto from 0.01, target -1 vs -3 (code 301e046)
cd /work/code/301e046
common=(reproduce case-a --local --seeds 1 --first-seed 17 --algos sac --backend sbx --plays 1000 --precollect 1000 --eval-every 250
  --eval-episodes 10 --random-episodes 10 --select-episodes 0 --best-constant --no-progress --jobs 1 --action structure --observe heights+tip
  --reward '{"growth_per_level": 0.35, "collapse_refund": true}'
  --lr 1e-4 --gradient-steps-per-action 0.25 --ent-coef auto_0.01 --success-stack 11)
/work/main/.venv/bin/python -m agent.cli "${common[@]}" --out /work/runs/a30_tall > /work/runs/a30_tall.log 2>&1 &
/work/main/.venv/bin/python -m agent.cli "${common[@]}" --target-entropy -3 --out /work/runs/a30_tall_t3 > /work/runs/a30_tall_t3.log 2>&1 &
wait
