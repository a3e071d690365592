#!/bin/bash
# issue 8: case A, SAC (sbx), 5 seeds x 500 plays: the structure-relative pose action, the tallest stack's top in the
# observation, the net reward (the paper's constants + collapse refund). Ran 2026-12-16 23:07-00:20 UTC (loaded).
# Compare on the same seeds:
#   .venv/bin/python bench/reproduce_compare.py structure+stack=<case_a_structure_stack run> structure+tip+net=<this run> --at 500 --algos sac
cd "$(dirname "$0")/../.."
exec .venv/bin/python -m agent.cli reproduce case-a --backend sbx --seeds 5 --algos sac --jobs 2 --plays 500 --precollect 1000 --eval-every 250 --out runs/case-a-structure-tip-net --action structure --observe heights+tip --reward net
