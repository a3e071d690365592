"""Keep each gf_pilot run's model at plays 250, 500 and 750 (checkpoint/model.zip is overwritten every 50 plays):
run_dir/at_N/{run.json, checkpoint/model.zip}, a folder load_policy reads."""
import json
import shutil
import time
import zipfile
from pathlib import Path

ROOT = Path("/work/runs/gf_pilot")
AT = (250, 500, 750, 1500)
while True:
    for run in ROOT.iterdir():
        st = run / "checkpoint" / "state.json"
        if not st.exists():
            continue
        try:
            plays = json.loads(st.read_text())["plays"]
        except Exception:
            continue
        if plays in AT and not (run / f"at_{plays}").exists():
            time.sleep(0.3)
            tmp = run / f".at_{plays}"
            (tmp / "checkpoint").mkdir(parents=True, exist_ok=True)
            shutil.copy(run / "checkpoint" / "model.zip", tmp / "checkpoint" / "model.zip")
            try:
                zipfile.ZipFile(tmp / "checkpoint" / "model.zip").testzip()
                if json.loads(st.read_text())["plays"] != plays:
                    raise ValueError("moved on")
            except Exception as exc:
                shutil.rmtree(tmp)
                print(run.name, plays, "retry", exc, flush=True)
                continue
            shutil.copy(run / "run.json", tmp / "run.json")
            tmp.rename(run / f"at_{plays}")
            print(run.name, "kept", plays, flush=True)
    time.sleep(1)
