"""The printed action's stages in-process, in wall or CPU time: ``bench/printing_http.py``'s columns run on the
``printing`` scene in this process (no manager, no HTTP), each act's stages (``time_s``) p50.

``--clock cpu`` times the stages (and the act) in CPU time of the process instead (``time.process_time``, all its
threads: what the box's load does not change), ``--root`` imports the scene from another tree (a git worktree of an
earlier commit, for before / after in one run). The scene's ``after_reply`` runs after each call, untimed, as the
worker runs it once the reply is sent (``--no-after-reply``: never, as an in-process ``LocalBackend`` calls the
scene). One JSON line out.

    .venv/bin/python bench/printing_stages.py [--encoder cae144] [--prints 40] [--clock wall|cpu] [--root DIR]
        [--no-after-reply]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
import types
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
#: services.process.WORKER_THREADS, set before numpy loads (numpy is imported in main)
WORKER_THREADS = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


class InProcess:
    """The scene called in this process the way ``bench/printing_http.py`` calls it through HTTP; with
    ``after_reply`` its ``after_reply`` after each call, as the worker runs it once a reply is sent (a tree without
    it: nothing), untimed."""

    def __init__(self, scene: Any, after_reply: bool = True) -> None:
        self.scene = scene
        self.after_reply = getattr(scene, "after_reply", None) if after_reply else None

    def call(self, command: str, args: dict[str, Any]) -> dict[str, Any]:
        from simulation.worker.scenes.printing import ActArgs, ResetArgs

        out = self.scene.reset(ResetArgs(**args)) if command == "reset" else self.scene.act(ActArgs(**args))
        if self.after_reply is not None:
            self.after_reply()
        return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--encoder", default="cae144")
    ap.add_argument("--material", default="ninjaflex")
    ap.add_argument("--prints", type=int, default=40)
    ap.add_argument("--warmup", type=int, default=8, help="printable actions before the timed ones")
    ap.add_argument("--clock", default="wall", choices=["wall", "cpu"])
    ap.add_argument("--root", default=str(HERE.parent), help="the tree to import the scene from")
    ap.add_argument("--no-after-reply", action="store_true", help="never call the scene's after_reply")
    args = ap.parse_args()
    for k, v in WORKER_THREADS.items():  # a worker's threads (services.process), before numpy and torch load
        os.environ.setdefault(k, v)
    import numpy as np

    root = Path(args.root).resolve()
    sys.path.insert(0, str(root / "bench"))  # that tree's printing_http, which puts that tree first on the path
    import printing_http

    from simulation.worker.scenes import printing
    from simulation.worker.scenes.printing import PrintingConfig, PrintingScene

    assert Path(printing.__file__).resolve().is_relative_to(root), (printing.__file__, root)

    if args.clock == "cpu":  # the scene's stage timer and the act's: CPU time of the process
        shim = types.SimpleNamespace(**{k: getattr(time, k) for k in dir(time) if not k.startswith("__")})
        shim.perf_counter = time.process_time
        printing.time = shim  # type: ignore[attr-defined]
        printing_http.time = shim  # type: ignore[attr-defined]
    cfg = PrintingConfig(encoder=args.encoder, material=args.material)  # type: ignore[arg-type]
    scene = PrintingScene(cfg, Path(tempfile.mkdtemp()))
    try:
        b = InProcess(scene, after_reply=not args.no_after_reply)
        printing_http.columns(b, cfg, args.warmup, 100)  # type: ignore[arg-type]  # other episodes' seeds
        rtt, infos = printing_http.columns(b, cfg, args.prints, 0)  # type: ignore[arg-type]
    finally:
        scene.close()
    stages = {k: round(float(np.median([i["time_s"][k] for i in infos])) * 1e3, 3) for k in infos[0]["time_s"]}
    print(json.dumps({"root": args.root, "encoder": args.encoder, "clock": args.clock,
                      "after_reply": not args.no_after_reply, "prints": len(rtt),
                      "act_ms": round(float(np.median(rtt)) * 1e3, 3), "stages_ms": stages}))


if __name__ == "__main__":
    main()
