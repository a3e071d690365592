"""Can a critic see the aim? Fit MLP critics to a case A run's own replay buffer, plain and relative (issue 30).

Reads ``RUN/checkpoint/replay_buffer.pkl`` of a run with ``--observe heights+tip`` and prints
1. the buffer's mean reward by the aim's distance from the observed tip (the drop's x, y minus the tip's, in units
   of the half field, as the action and the tip observation are normalised), what the data says;
2. for two critics of the plan's shape (256 x 256, ReLU, Adam, batch 256) fitted by regression to the immediate
   reward for ``--steps`` steps at ``--lr``: the input ``[obs, action]`` (SAC's critic) and ``[obs, d, |d|, action]``
   with ``d`` the aim minus the tip (``--critic-relative tip``, :mod:`agent.critic_features`): their mean prediction
   over 200 buffer states with the drop put at offsets 0 .. 0.3 from the tip along x.

A critic that gives the same value at every offset offers the actor no gradient toward the tip. Torch, CPU, one
thread; seconds.

    .venv/bin/python bench/critic_landscape.py /work/runs/a30_var_r1/sac_s17 --steps 2250 --lr 1e-4
"""

from __future__ import annotations

import argparse
import itertools
import pickle
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

N_HEIGHTS = 144  # the 12 x 12 heights before the tip's x, y (agent.learners.CRITIC_RELATIVE_NAMES["tip"])
OFFSETS = (0.0, 0.04, 0.08, 0.16, 0.3)
BINS = (0.0, 0.02, 0.05, 0.08, 0.12, 0.2, 0.4, 3.0)


def load(run: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``obs (n, 148)``, ``actions (n, 6)``, ``rewards (n,)`` of the run's saved replay buffer (SB3's pickle)."""
    with (run / "checkpoint" / "replay_buffer.pkl").open("rb") as f:
        rb = pickle.load(f)
    n = rb.buffer_size if rb.full else rb.pos
    obs = rb.observations[:n, 0].astype(np.float32)
    if obs.shape[1] < N_HEIGHTS + 2:
        raise SystemExit(f"expected a run with --observe heights+tip ({N_HEIGHTS + 4} values), got {obs.shape[1]}")
    return obs, rb.actions[:n, 0].astype(np.float32), rb.rewards[:n, 0].astype(np.float32)


def features(obs: np.ndarray, act: np.ndarray, relative: bool) -> np.ndarray:
    x = [obs, act]
    if relative:
        d = act[:, :2] - obs[:, N_HEIGHTS:N_HEIGHTS + 2]
        x = [obs, d, np.linalg.norm(d, axis=1, keepdims=True), act]
    return np.concatenate(x, axis=1).astype(np.float32)


def fit(x: np.ndarray, y: np.ndarray, steps: int, lr: float, seed: int) -> tuple[nn.Module, float]:
    torch.manual_seed(seed)
    net = nn.Sequential(nn.Linear(x.shape[1], 256), nn.ReLU(), nn.Linear(256, 256), nn.ReLU(), nn.Linear(256, 1))
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    xt, yt = torch.from_numpy(x), torch.from_numpy(y)[:, None]
    loss = torch.zeros(())
    for _ in range(steps):
        idx = torch.randint(0, len(x), (256,))
        loss = ((net(xt[idx]) - yt[idx]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    return net, float(loss.detach())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", type=Path, help="a run folder with checkpoint/replay_buffer.pkl (heights+tip)")
    ap.add_argument("--steps", type=int, default=2250, help="regression steps (the variant plan's critic updates "
                    "in 1500 plays: 9000 actions x 0.25)")
    ap.add_argument("--lr", type=float, default=1e-4)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    obs, act, rew = load(args.run)
    tip = obs[:, N_HEIGHTS:N_HEIGHTS + 2]
    d = np.linalg.norm(act[:, :2] - tip, axis=1)
    print(f"{args.run}: {len(obs)} transitions\n\n| aim from the tip (half fields) | transitions | reward mean | std |")
    print("|---|---|---|---|")
    for lo, hi in itertools.pairwise(BINS):
        m = (d >= lo) & (d < hi)
        if m.any():
            print(f"| {lo:.2f}-{hi:.2f} | {m.sum()} | {rew[m].mean():.3f} | {rew[m].std():.3f} |")
    sel = np.random.default_rng(args.seed).choice(len(obs), 200, replace=False)
    print(f"\ncritics fitted to the immediate reward, {args.steps} steps at lr {args.lr:g}: mean prediction with the "
          "drop at these offsets from the tip\n")
    print("| critic input | final batch loss | " + " | ".join(f"{o:g}" for o in OFFSETS) + " |")
    print("|---|---|" + "---|" * len(OFFSETS))
    for relative in (False, True):
        net, loss = fit(features(obs, act, relative), rew, args.steps, args.lr, args.seed)
        row = []
        for off in OFFSETS:
            a = act[sel].copy()
            a[:, :2] = tip[sel] + np.array([off, 0.0], np.float32)
            with torch.no_grad():
                row.append(float(net(torch.from_numpy(features(obs[sel], a, relative))).mean()))
        name = "[obs, d, abs(d), action]" if relative else "[obs, action]"
        print(f"| {name} | {loss:.4f} | " + " | ".join(f"{v:.3f}" for v in row) + " |")
    print(f"\n{time.perf_counter() - t0:.0f} s; command: .venv/bin/python bench/critic_landscape.py "
          + " ".join(sys.argv[1:] if argv is None else argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
