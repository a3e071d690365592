#!/bin/bash
# issue 14: SB3 SAC beside the sbx run of bench/results/case_a_structure_tip_net -- the same settings (structure
# action, tip observation, net reward), seeds 0-4, 500 plays, started from the SAME 1000 random plays (that run's
# data/ and baselines were copied into this folder first). Ran 2026-12-17 00:53-02:16 UTC, one job, the CAE training
# of issue 11 on the other core. Compare, paired by seed:
#   .venv/bin/python bench/reproduce_compare.py sb3=<this run> sbx=<case_a_structure_tip_net run> --at 500 --algos sac
cd "$(dirname "$0")/../.."
exec .venv/bin/python -m agent.cli reproduce case-a --backend sb3 --seeds 5 --algos sac --jobs 1 --plays 500 --precollect 1000 --eval-every 250 --out runs/case-a-parity-sb3 --action structure --observe heights+tip --reward net
