"""State encoders of case study B (simulation/state): encode / decode ms, wire bytes per step, worker RSS.

For each encoder (raw, cp1, cp4, cp12, cae144) over real SDFs (64^3, ``mesh_sdf_grid`` 5 cm around grown states
of 5-30 segments): encode ms and decode ms (p50 over the states), the bytes of its JSON wire form per step
(``json.dumps`` and ``orjson.dumps`` of ``to_wire``), ``from_wire`` ms, the relative reconstruction error
``||x - decode(encode(x))|| / ||x||`` and the RSS of a fresh process that made the encoder and encoded one grid.
cae144 runs with RANDOM weights saved to a temp file: its timings and bytes hold for the shipped, trained model
(they do not depend on the values of the weights), its reconstruction error does not (`deepbuilder cae eval`).

``--sweep`` prints the CP error vs ``n_iter_max`` table behind ``encoders.CP_N_ITER_MAX``.
``--threads N`` limits BLAS (and torch) to N threads, as a worker sharing the cores with others would.

Run: .venv/bin/python bench/printing_encoders.py [--states 20] [--threads 1] [--sweep]
"""

from __future__ import annotations

import argparse
import os
import sys

if __name__ == "__main__":  # the BLAS thread count must be set before numpy loads
    _ap = argparse.ArgumentParser(add_help=False)
    _ap.add_argument("--threads", type=int, default=0)
    _threads = _ap.parse_known_args()[0].threads
    if _threads:
        for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ[_var] = str(_threads)

import json
import subprocess
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import orjson

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from geometry_service.lib.scenarios import grow_state  # noqa: E402
from geometry_service.lib.sdf import Grid, mesh_sdf_grid  # noqa: E402
from simulation.state import CPEncoder, Encoder, from_wire, make_encoder  # noqa: E402

SHAPE = (64, 64, 64)
T = TypeVar("T")
SEGMENTS = (5, 10, 20, 30)


def grown_sdfs(n: int) -> tuple[list[np.ndarray], list[np.ndarray], float]:
    """``n`` SDFs ``(64, 64, 64)`` float32 of grown states (seeds 0.., segments cycling 5/10/20/30), their grid
    bounds ``(2, 3)``, and the p50 ms of the SDF itself."""
    sdfs, bounds, ts = [], [], []
    for seed in range(n):
        state = grow_state(np.random.default_rng(seed), segments=SEGMENTS[seed % len(SEGMENTS)])
        v, f = state.mesh()
        lo, hi = np.asarray(state.solid.bounding_box()).reshape(2, 3)
        b = np.stack([lo - 0.05, hi + 0.05])
        t0 = time.perf_counter()
        sdfs.append(mesh_sdf_grid(v, f, Grid(b, SHAPE)).astype(np.float32))
        ts.append(time.perf_counter() - t0)
        bounds.append(b)
    return sdfs, bounds, float(np.median(ts)) * 1e3


def p50_ms(fn: Callable[[T], Any], inputs: list[T]) -> tuple[float, float, list[Any]]:
    """p50 and p90 ms of ``fn`` over ``inputs`` (after one warm-up call), and its outputs."""
    fn(inputs[0])
    ts, outs = [], []
    for x in inputs:
        t0 = time.perf_counter()
        outs.append(fn(x))
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)) * 1e3, float(np.percentile(ts, 90)) * 1e3, outs


def worker_rss_mb(name: str, weights: Path | None, threads: int) -> float:
    """RSS (MB) of a fresh process that imported the package, made ``name`` and encoded one grid."""
    code = (
        "import sys, numpy as np, psutil\n"
        f"sys.path.insert(0, {str(ROOT)!r})\n"
        "from simulation.state import make_encoder\n"
        f"e = make_encoder({name!r}, weights={str(weights) if weights else None!r})\n"
        "x = np.add.outer(np.add.outer(np.arange(64.0), np.arange(64.0)), np.arange(64.0)).astype(np.float32)\n"
        "e.encode(x)\n"
        "print(psutil.Process().memory_info().rss, 'torch' in sys.modules)\n"
    )
    env = dict(os.environ)
    if threads:
        env.update({v: str(threads) for v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")})
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300,
                         check=True)
    return int(out.stdout.split()[0]) / 2**20


def sweep(sdfs: list[np.ndarray]) -> None:
    """CP relative error and encode ms vs n_iter_max (tol 0: every iteration runs)."""
    print("\nCP error vs n_iter_max (tol 0), mean / max relative error ||x - x_hat|| / ||x||, encode p50 ms:")
    for rank in (1, 4, 12):
        for it in (1, 2, 3, 5, 10, 20, 50, 100):
            enc = CPEncoder(rank, SHAPE, n_iter_max=it, tol=0.0)
            ms, _, zs = p50_ms(enc.encode, sdfs)
            errs = [float(np.linalg.norm(enc.decode(z) - x) / np.linalg.norm(x)) for z, x in zip(zs, sdfs, strict=True)]
            print(f"  cp{rank:<3d} n_iter_max {it:4d}   err mean {np.mean(errs):.4f} max {np.max(errs):.4f}   "
                  f"encode p50 {ms:7.1f} ms", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--states", type=int, default=20)
    ap.add_argument("--threads", type=int, default=0, help="BLAS/torch threads (0: the libraries' default)")
    ap.add_argument("--sweep", action="store_true", help="also the CP error vs n_iter_max table (10 states)")
    ap.add_argument("--no-rss", action="store_true", help="skip the fresh-process RSS measurements")
    args = ap.parse_args()
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    load = os.getloadavg()[0]
    sdfs, _, sdf_ms = grown_sdfs(args.states)
    print(f"{len(sdfs)} SDFs 64^3 of grown states ({'/'.join(map(str, SEGMENTS))} segments), SDF p50 "
          f"{sdf_ms:.1f} ms; threads {args.threads or 'default'}; load average {load:.2f} at the start")
    tmp = tempfile.TemporaryDirectory()
    weights = Path(tmp.name) / "cae144-random.pt"
    import torch

    from simulation.state.cae import CAE, save_weights

    torch.manual_seed(0)
    save_weights(CAE(144), weights, grid_bounds=[[-0.5, -0.5, 0.0], [0.5, 0.5, 1.0]], seed=0,
                 data_recipe="untrained: random initialisation (benchmark of timing only)")
    encoders: list[tuple[str, Encoder]] = [(n, make_encoder(n, SHAPE)) for n in ("raw", "cp1", "cp4", "cp12")]
    encoders.append(("cae144 (random weights)", make_encoder("cae144", SHAPE, weights=weights)))
    print(f"\n{'encoder':24s} {'size':>7s} {'encode p50':>11s} {'p90':>8s} {'decode p50':>11s} {'json B':>9s} "
          f"{'orjson B':>9s} {'from_wire':>10s} {'rel err':>8s} {'RSS MB':>7s}")
    for label, enc in encoders:
        enc_ms, enc_p90, zs = p50_ms(enc.encode, sdfs)
        dec_ms, _, recs = p50_ms(enc.decode, zs)
        wires = [enc.to_wire(z) for z in zs]
        json_b = int(np.median([len(json.dumps(w)) for w in wires]))
        orjson_b = int(np.median([len(orjson.dumps(w)) for w in wires]))
        texts = [json.dumps(w) for w in wires]
        fw_ms, _, _ = p50_ms(lambda t: from_wire(json.loads(t)), texts)
        if label.startswith("cae"):
            err = "n/a"
        else:
            rel = [np.linalg.norm(r - x) / np.linalg.norm(x) for r, x in zip(recs, sdfs, strict=True)]
            err = f"{np.mean(rel):.4f}"
        rss = "-"
        if not args.no_rss:
            rss = f"{worker_rss_mb(enc.name, weights if label.startswith('cae') else None, args.threads):.0f}"
        print(f"{label:24s} {enc.size:7d} {enc_ms:8.1f} ms {enc_p90:5.1f} ms {dec_ms:8.1f} ms {json_b:9d} "
              f"{orjson_b:9d} {fw_ms:7.2f} ms {err:>8s} {rss:>7s}", flush=True)
    print("(cae144: RANDOM weights, no trained ones exist yet -- its ms and bytes hold for a trained model, "
          "its reconstruction error would not, so none is shown; RSS: a fresh process after make_encoder + one "
          "encode)")
    if args.sweep:
        sweep(sdfs[::2][:10])
    print(f"load average {os.getloadavg()[0]:.2f} at the end")
    cmd = f".venv/bin/python bench/printing_encoders.py --states {args.states}"
    cmd += f" --threads {args.threads}" if args.threads else ""
    cmd += " --sweep" if args.sweep else ""
    cmd += " --no-rss" if args.no_rss else ""
    print(f"command: {cmd}")


if __name__ == "__main__":
    main()
