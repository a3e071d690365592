"""The whole SDF (the scene's path for ``cp4``) of this tree against another tree's: the same values, and the time.

The state meshes of ``bench/sdf_truncated.py`` (the columns of ``bench/printing_http.py`` and grown states, both
materials), made once by this tree; then each tree's :class:`geometry_service.lib.sdf_incremental.IncrementalSDF`
(whole, no truncation) updates through them in its own process, ABBA (the other tree, this one, this one, the other),
``--repeat`` times: CPU ms p50 per print, and whether the SDFs are the same bit for bit.

    .venv/bin/python bench/sdf_same_as_tree.py --root /path/to/worktree [--prints 40] [--seeds 1] [--segments 30]
"""

from __future__ import annotations

import argparse
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def run(root: Path, meshes_file: Path, out_file: Path, repeat: int) -> None:
    """In this process, from ``root``: the whole SDF updated through every sequence of ``meshes_file``."""
    sys.path.insert(0, str(root))
    from geometry_service.lib import sdf_incremental
    from simulation.state.grid import play_volume_grid
    from simulation.worker.scenes.printing_spec import PrintingConfig

    assert Path(sdf_incremental.__file__).resolve().is_relative_to(root)
    grid = play_volume_grid(PrintingConfig())
    sets = pickle.loads(meshes_file.read_bytes())
    outs, cpu = {}, {}
    for name, meshes in sets.items():
        times = []
        for _ in range(repeat):
            inc = sdf_incremental.IncrementalSDF(grid)
            got, t = [], []
            for v, f in meshes:
                c0 = time.process_time()
                got.append(inc.update(v, f))
                t.append(time.process_time() - c0)
            times.append(t)
        outs[name] = np.stack(got)
        cpu[name] = float(np.median(np.median(np.array(times), axis=0))) * 1e3
    np.savez(out_file, **outs)
    print(" ".join(f"{k} {v:.2f}" for k, v in cpu.items()))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--root", required=True, help="the other tree (a git worktree of an earlier commit)")
    ap.add_argument("--prints", type=int, default=40)
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--segments", type=int, default=30)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--run", nargs=3, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.run:
        run(Path(args.run[0]).resolve(), Path(args.run[1]), Path(args.run[2]), args.repeat)
        return
    sys.path.insert(0, str(HERE))
    from sdf_incremental import grown_meshes
    from sdf_truncated import column_meshes

    sets = {"columns": column_meshes(args.prints)}
    for material in ("rigid", "ninjaflex"):
        sets[material] = [m for seed in range(args.seeds) for m in grown_meshes(material, seed, args.segments)]
    with tempfile.TemporaryDirectory() as tmp:
        meshes_file = Path(tmp) / "meshes.pkl"
        meshes_file.write_bytes(pickle.dumps(sets))
        trees = [Path(args.root).resolve(), HERE.parent, HERE.parent, Path(args.root).resolve()]
        outs = []
        print(f"CPU ms p50 per print ({', '.join(f'{k} {len(v)} states' for k, v in sets.items())}):")
        for k, tree in enumerate(trees):
            out = Path(tmp) / f"{k}.npz"
            line = subprocess.run([sys.executable, __file__, "--root", str(tree), "--repeat", str(args.repeat), "--run",
                                   str(tree), str(meshes_file), str(out)], check=True, capture_output=True,
                                  text=True).stdout.strip().splitlines()[-1]
            print(f"  {'other' if k in (0, 3) else 'this '} {tree}: {line}")
            outs.append(np.load(out))
        for name in sets:
            same = all(np.array_equal(outs[0][name], o[name]) for o in outs[1:])
            print(f"  {name}: the same SDFs bit for bit: {same}")
    print(f"command: .venv/bin/python bench/sdf_same_as_tree.py --root {args.root} --prints {args.prints} "
          f"--seeds {args.seeds} --segments {args.segments} --repeat {args.repeat}")


if __name__ == "__main__":
    main()
