#!/bin/bash
# issue 35: the 10 gf_pilot runs (kept at 2000 in at_2000) trained on to 3000 plays (code 90a5646)
R=/work/runs/gf_pilot
cd /work/code/90a5646
more() { nice -n 5 /work/main/.venv/bin/python -m agent.cli train --resume --run-dir $R/$1 --plays 3000 --no-progress >> $R/$1.log 2>&1; }
(more her_s1; more her_s2; more sac_s3; more her_s4; more sac_s0) &
(more sac_s1; more sac_s2; more her_s3; more sac_s4; more her_s0) &
wait
