#!/bin/bash
# issue 8: case A, SAC (sbx), the structure-relative pose action, the paper's reward, and the tallest stack's top in the
# observation (--observe heights+tip); 5 seeds planned, 2 done (seeds 2-3 were stopped early for the stack-reward run);
# compare with case_a_structure (the same without the tip) on the same seeds:
#   .venv/bin/python bench/reproduce_compare.py structure=<case_a_structure run> structure+tip=<this run> --at 500 --algos sac
cd "$(dirname "$0")/../.."
exec .venv/bin/python -m agent.cli reproduce case-a --backend sbx --seeds 5 --algos sac --jobs 2 --plays 500 --precollect 1000 --eval-every 250 --out runs/case-a-structure-tip --action structure --observe heights+tip
