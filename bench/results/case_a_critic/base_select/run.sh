#!/bin/bash
# issue 30, case A base: the mean penalty + relative critic plan (bench/results/case_a_critic/base/run.sh) with checkpoint selection on 10 validation episodes per evaluation; random plays and baselines copied from a30_mreg_crel (code 93a3d1f)
cd /work/code/93a3d1f
nice -n 10 /work/main/.venv/bin/python -m agent.cli reproduce case-a --local --seeds 5 --first-seed 17 --algos sac --backend sbx --plays 1000 --precollect 1000 --eval-every 250 \
  --eval-episodes 10 --random-episodes 10 --select-episodes 10 --best-constant --no-progress --jobs 1 --action structure --observe heights+tip \
  --reward '{"growth_per_level": 0.35, "collapse_refund": true}' \
  --lr 1e-4 --gradient-steps-per-action 0.25 --ent-coef auto_0.01 --success-stack 11 --target-entropy -3 --mean-reg 0.1 --critic-relative tip --out /work/runs/a30_sel > /work/runs/a30_sel.log 2>&1
