#!/bin/bash
# issue 30, case A variant: the a30_var_crel_mreg plan (seeds 17-21) grown from 1500 to 3000 plays in place (code ff0dd21)
while pgrep -f "a30_var_crel_mreg.sh" > /dev/null; do sleep 20; done
cp /work/runs/a30_var_crel_mreg/report.md /work/runs/a30_var_crel_mreg/report_1500.md
cd /work/code/ff0dd21
nice -n 2 /work/main/.venv/bin/python -m agent.cli reproduce case-a --local --seeds 5 --first-seed 17 --algos sac --backend sbx --plays 3000 --precollect 1000 --eval-every 250 \
  --eval-episodes 10 --random-episodes 10 --select-episodes 0 --best-constant --no-progress --jobs 2 --action structure --observe heights+tip \
  --config '{"initial_stacks": [2, 3], "initial_stack_blocks": [3, 5]}' --play-length 6 --reward 'tall' --critic-relative tip --mean-reg 0.1 \
  --lr 1e-4 --gradient-steps-per-action 0.25 --ent-coef auto_0.01 --success-stack 11 --target-entropy -3 --out /work/runs/a30_var_crel_mreg >> /work/runs/a30_var_crel_mreg.log 2>&1
