"""The printing scene's replies of this tree against another's (a worktree of an earlier commit) on the same
actions: ``bench/printing_http.py``'s columns and its uniform random actions, in-process, each tree in a process of
its own, the tool paths' way points in the replies; every reply field compared exactly but the timings
(``time_s``, the plan's ``seconds``). This tree's scene gets its ``after_reply`` after each call as in a worker
(``--no-after-reply``: never, as in-process callers run it).

    .venv/bin/python bench/printing_same_as_tree.py --other /work/code/h34b [--encoder heights16] [--prints 40]
        [--random 50] [--material ninjaflex] [--no-after-reply]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
TIMINGS = ("time_s", "seconds")


def _strip(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _strip(v) for k, v in x.items() if k not in TIMINGS}
    if isinstance(x, list):
        return [_strip(v) for v in x]
    return x


def dump(root: Path, encoder: str, material: str, prints: int, random: int, out: Path, after_reply: bool) -> None:
    """Run in ``root``'s tree: every reply of the columns and the random actions, timings left out, to ``out``."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    sys.path.insert(0, str(root / "bench"))
    import printing_http
    import printing_stages

    from simulation.worker.scenes import printing
    from simulation.worker.scenes.printing import PrintingConfig, PrintingScene

    assert Path(printing.__file__).resolve().is_relative_to(root), (printing.__file__, root)
    cfg = PrintingConfig(encoder=encoder, material=material)  # type: ignore[arg-type]
    scene = PrintingScene(cfg, Path(tempfile.mkdtemp()))
    replies: list[Any] = []
    # the worker's after_reply after each call (a tree without it: nothing); off: as in-process callers run it
    b = printing_stages.InProcess(scene) if after_reply else printing_stages.InProcess(scene, after_reply=False)
    call = b.call

    def with_paths(command: str, args: dict[str, Any]) -> dict[str, Any]:  # the tool paths' way points too
        replies.append(_strip(call(command, {**args, "waypoints": True} if command == "act" else args)))
        return replies[-1]

    b.call = with_paths  # type: ignore[method-assign]
    try:
        printing_http.columns(b, cfg, prints, 0)  # type: ignore[arg-type]
        printing_http.random_actions(b, random, 34)  # type: ignore[arg-type]
    finally:
        scene.close()
    out.write_text(json.dumps(replies))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--other", required=True, help="the other tree (a worktree)")
    ap.add_argument("--encoder", default="heights16")
    ap.add_argument("--material", default="ninjaflex")
    ap.add_argument("--prints", type=int, default=40)
    ap.add_argument("--random", type=int, default=50)
    ap.add_argument("--no-after-reply", action="store_true",
                    help="this tree's scene without its after_reply calls (as in-process callers run it)")
    ap.add_argument("--dump", help=argparse.SUPPRESS)
    ap.add_argument("--root", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.dump:
        dump(Path(args.root), args.encoder, args.material, args.prints, args.random, Path(args.dump),
             not args.no_after_reply)
        return
    got = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, root in (("this", HERE.parent), ("other", Path(args.other).resolve())):
            out = Path(tmp) / f"{name}.json"
            env = {**os.environ, "PYTHONPATH": str(root)}
            subprocess.run([sys.executable, str(HERE / "printing_same_as_tree.py"), "--other", args.other,
                            "--encoder", args.encoder, "--material", args.material, "--prints", str(args.prints),
                            "--random", str(args.random), "--dump", str(out), "--root", str(root),
                            *(["--no-after-reply"] if args.no_after_reply and name == "this" else [])],
                           check=True, env=env, cwd=root)
            got[name] = json.loads(out.read_text())
    a, b = got["this"], got["other"]
    differ = [i for i, (x, y) in enumerate(zip(a, b, strict=True)) if x != y]
    printed = sum(1 for r in a if r.get("printable"))
    print(json.dumps({"encoder": args.encoder, "material": args.material, "after_reply": not args.no_after_reply,
                      "replies": len(a), "printed": printed,
                      "differ": len(differ), "first_differing": differ[:5]}))
    if differ:
        x, y = a[differ[0]], b[differ[0]]
        print({k: (x.get(k), y.get(k)) for k in sorted(set(x) | set(y)) if x.get(k) != y.get(k)})
        sys.exit(1)


if __name__ == "__main__":
    main()
