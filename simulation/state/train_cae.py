"""Training of the state CAE (:class:`simulation.state.cae.CAE`) on a data folder of :mod:`simulation.state.data`.

The loss is the MSE between the CAE's reconstruction of the *noisy* SDF (1.5 mm Gaussian noise, the paper's) and
the *clean* SDF, over the whole ``(64, 64, 64)`` grid, in metres squared. The optimiser is the paper's by default:
SGD, momentum 0.7, learning rate 0.02, no weight decay (paper, "optimizer parameters for CAE training");
``optimizer="adam"`` (lr 1e-3 unless given) is offered beside it, to be chosen by measurement (bench/RESULTS.md).

A run folder holds::

    config.json        the run's settings (a resume keeps them; only steps and minutes may grow)
    train.csv          step, samples, epoch, loss, lr, elapsed_s, samples_per_s (every log_every steps)
    val.csv            step, val_mse, val_near_mae_mm, val_iou (every eval_every steps and at the end)
    tb/                TensorBoard (train/loss, val/mse, val/near_mae_mm, val/iou)
    checkpoint.pt      model, optimiser, step, samples seen, RNG state (every checkpoint_every steps, at the end,
                       and on Ctrl-C); ``resume=True`` continues from it with the same batch order
    cae<latent>.pt     the final weights (:func:`simulation.state.cae.save_weights`: grid, data recipe with the
                       manifest's sha256, seed, validation metrics)

Batches: epoch ``e`` visits the training states in the order ``np.random.default_rng([seed, e]).permutation``,
``batch_size`` at a time (the last short batch of an epoch is dropped), so a resumed run sees what an uninterrupted
one would. Torch runs with ``threads`` intra-op threads (1 by default: the machine is shared).

What makes the problem easier (issue 34, measured in bench/RESULTS.md on the same data and CPU budget): ``arch``
``strided`` (:class:`simulation.state.cae.StridedCAE`, a fifth of the encoder's multiply-adds), ``truncation_voxels``
(the SDF clamped to a few voxels: the model reconstructs the band where the surface is, not the far field),
``surface_weight`` (the loss weighs the voxels within ``NEAR_VOXELS`` of the surface 1 + this much more, normalised
by the mean weight), ``augment`` (each sample turned by a random multiple of 90 degrees about z and mirrored in x with
probability 1/2: the play volume's grid is square in x, y and centred on the field, so these map it onto itself).
``cpu_minutes`` stops after that much CPU time of the process, a budget that the machine's load does not change.

Validation metrics (:func:`evaluate_model`) are on *clean* inputs, as the encoder sees them in the scene: MSE (m^2),
mean absolute error near the surface (|true SDF| < 2 voxels, mm) and the IoU of the solids (SDF < 0).
"""

from __future__ import annotations

import csv
import json
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch

from simulation.state.cae import ARCHS, GRID_SHAPE, Autoencoder, make_model, save_weights
from simulation.state.data import CAEDataset, Recipe, manifest_sha256

logger = logging.getLogger(__name__)

OPTIMIZERS = ("sgd", "adam")
#: learning rate per optimiser when none is given (SGD: the paper's)
DEFAULT_LR = {"sgd": 0.02, "adam": 1e-3}
CHECKPOINT = "checkpoint.pt"
TRAIN_FIELDS = ("step", "samples", "epoch", "loss", "lr", "elapsed_s", "samples_per_s")
VAL_FIELDS = ("step", "val_mse", "val_near_mae_mm", "val_iou", "cpu_s")
#: voxels from the surface that count as "near" in the metrics
NEAR_VOXELS = 2.0
#: the training states a finished run measures its latent's mean and std on (:func:`latent_stats`), at most
LATENT_STATS_STATES = 1000
#: the smallest std :func:`latent_stats` gives a latent unit (a unit that never moves is divided by this)
LATENT_STD_FLOOR = 1e-6


@dataclass
class TrainConfig:
    """A CAE training run's settings (see the module doc)."""

    data: str
    run_dir: str
    latent: int = 144
    steps: int = 2000
    batch_size: int = 8
    optimizer: str = "sgd"
    lr: float | None = None
    momentum: float = 0.7
    weight_decay: float = 0.0
    checkpoint_every: int = 500
    eval_every: int = 250
    log_every: int = 10
    #: validation states used by the evaluations (None: all)
    val_count: int | None = None
    threads: int = 1
    seed: int = 0
    #: training input noise (m); None: the data recipe's (1.5 mm)
    noise_std: float | None = None
    #: first training states only (None: all): an overfitting check on a tiny fixed set
    train_limit: int | None = None
    #: stop after this many minutes of training (checkpoint and weights as at the end); None: no limit
    minutes: float | None = None
    progress: bool = True
    #: the architecture (``simulation.state.cae.ARCHS``)
    arch: str = "paper"
    #: clamp the SDF to this many voxel edges (the grid's largest) for input and target; None: the whole SDF
    truncation_voxels: float | None = None
    #: extra loss weight of the voxels near the surface (0: plain MSE)
    surface_weight: float = 0.0
    #: random turns about z and mirrors of each training sample
    augment: bool = False
    #: stop after this many minutes of the process's CPU time; None: no limit
    cpu_minutes: float | None = None

    def __post_init__(self) -> None:
        if self.optimizer not in OPTIMIZERS:
            raise ValueError(f"expected an optimizer out of {list(OPTIMIZERS)}, got {self.optimizer!r}")
        if self.latent < 1 or self.steps < 0 or self.batch_size < 1 or self.threads < 1:
            raise ValueError(f"expected latent, batch_size, threads >= 1 and steps >= 0, got {self.latent}, "
                             f"{self.batch_size}, {self.threads}, {self.steps}")
        if min(self.checkpoint_every, self.eval_every, self.log_every) < 1:
            raise ValueError("expected checkpoint_every, eval_every and log_every >= 1")
        if self.arch not in ARCHS:
            raise ValueError(f"expected an arch out of {list(ARCHS)}, got {self.arch!r}")
        if self.surface_weight < 0 or (self.truncation_voxels is not None and not self.truncation_voxels > 0):
            raise ValueError(f"expected surface_weight >= 0 and truncation_voxels > 0 or None, got "
                             f"{self.surface_weight}, {self.truncation_voxels}")

    @property
    def learning_rate(self) -> float:
        return float(DEFAULT_LR[self.optimizer] if self.lr is None else self.lr)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def make_optimizer(cfg: TrainConfig, params: Any) -> torch.optim.Optimizer:
    """SGD (momentum, no Nesterov) or Adam with ``cfg``'s learning rate and weight decay."""
    if cfg.optimizer == "sgd":
        return torch.optim.SGD(params, lr=cfg.learning_rate, momentum=cfg.momentum, weight_decay=cfg.weight_decay)
    return torch.optim.Adam(params, lr=cfg.learning_rate, weight_decay=cfg.weight_decay)


# ------------------------------------------------------------------------------------------------- metrics
def reconstruction_metrics(target: np.ndarray, recon: np.ndarray, spacing: float) -> dict[str, float]:
    """Per state: ``target``, ``recon : (n0, n1, n2)`` (m); ``spacing`` the largest voxel edge (m).

    ``mse`` (m^2) over the grid; ``near_mae_mm`` / ``near_rmse_mm`` over the voxels with ``|target| < 2 voxels``;
    ``iou`` of the solids ``target < 0`` and ``recon < 0`` (1 when both are empty).
    """
    t = np.asarray(target, dtype=np.float64)
    r = np.asarray(recon, dtype=np.float64)
    err = r - t
    near = np.abs(t) < NEAR_VOXELS * spacing
    a, b = t < 0, r < 0
    union = int(np.count_nonzero(a | b))
    iou = 1.0 if union == 0 else int(np.count_nonzero(a & b)) / union
    ne = err[near]
    return {"mse": float(np.mean(err**2)),
            "near_mae_mm": float(np.mean(np.abs(ne)) * 1e3) if ne.size else 0.0,
            "near_rmse_mm": float(np.sqrt(np.mean(ne**2)) * 1e3) if ne.size else 0.0,
            "iou": float(iou)}


@torch.inference_mode()
def evaluate_model(model: Autoencoder, dataset: CAEDataset, count: int | None = None, batch_size: int = 8
                   ) -> dict[str, float]:
    """Mean :func:`reconstruction_metrics` of ``model`` (put in eval mode, then back) on the first ``count``
    states of ``dataset`` (clean inputs): ``val_mse``, ``val_near_mae_mm``, ``val_near_rmse_mm``, ``val_iou``.
    A truncated model is measured against the truncated SDF it reconstructs (the near-surface error and the IoU
    are the same either way: the truncation lies beyond the near band)."""
    n = len(dataset) if count is None else min(count, len(dataset))
    if n == 0:
        return {}
    spacing = float(dataset.grid().spacing.max())
    was_training = model.training
    model.eval()
    rows: list[dict[str, float]] = []
    try:
        for s in range(0, n, batch_size):
            idx = range(s, min(n, s + batch_size))
            x = torch.from_numpy(np.stack([dataset.clean(i) for i in idx]))[:, None]
            recon = model(x)[0][:, 0].numpy()
            clean = model.target(x)[:, 0].numpy()
            rows += [reconstruction_metrics(c, r, spacing) for c, r in zip(clean, recon, strict=True)]
    finally:
        model.train(was_training)
    return {f"val_{k}": float(np.mean([r[k] for r in rows])) for k in rows[0]}


@torch.inference_mode()
def latent_stats(model: Autoencoder, dataset: CAEDataset, count: int | None = None, batch_size: int = 8
                 ) -> tuple[np.ndarray, np.ndarray]:
    """``(mean, std)``, each ``(latent,)`` float64: per latent unit, the mean and the standard deviation of
    ``model``'s encodings (eval mode) of the first ``count`` clean states of ``dataset``; a std below
    :data:`LATENT_STD_FLOOR` is raised to it (a unit that never moves is not divided by zero)."""
    n = len(dataset) if count is None else min(count, len(dataset))
    if n < 2:
        raise ValueError(f"expected >= 2 states to measure the latent on, got {n}")
    was_training = model.training
    model.eval()
    try:
        zs = [model.encode(torch.from_numpy(np.stack([dataset.clean(i) for i in range(s, min(n, s + batch_size))]))
                           [:, None]) for s in range(0, n, batch_size)]
    finally:
        model.train(was_training)
    z = torch.cat(zs).double().numpy()
    return z.mean(axis=0), np.maximum(z.std(axis=0), LATENT_STD_FLOOR)


# ------------------------------------------------------------------------------------------------- logs
def _rewrite_upto(path: Path, names: Sequence[str], step: int) -> None:
    """Keep the rows of a CSV log up to ``step`` (a resume drops what came after the checkpoint)."""
    if not path.exists():
        return
    with path.open(newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if int(float(r["step"])) <= step]
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(names))
        w.writeheader()
        w.writerows(rows)


def _append(path: Path, names: Sequence[str], row: dict[str, Any]) -> None:
    new = not path.exists()
    with path.open("a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(names))
        if new:
            w.writeheader()
        w.writerow({k: row.get(k, "") for k in names})


def read_csv(path: Path | str) -> list[dict[str, float]]:
    """A run's ``train.csv`` or ``val.csv`` as rows of floats."""
    with Path(path).open(newline="") as fh:
        return [{k: float(v) for k, v in r.items() if v != ""} for r in csv.DictReader(fh)]


# ------------------------------------------------------------------------------------------------- the run
def _batches(n: int, batch_size: int, seed: int, epoch: int) -> list[np.ndarray]:
    """Epoch ``epoch``'s batches of indices into ``n`` states (the short last one dropped unless it is all)."""
    order = np.random.default_rng([seed, epoch]).permutation(n)
    if n < batch_size:
        return [order]
    k = n // batch_size
    return [order[i * batch_size:(i + 1) * batch_size] for i in range(k)]


def augment_batch(x: torch.Tensor, y: torch.Tensor, rng: np.random.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """``x``, ``y : (B, 1, n, n, nz)``, each sample turned by a random multiple of 90 degrees about z (axes 2, 3) and
    mirrored in x with probability 1/2, the same way for input and target."""
    xs, ys = [], []
    for i in range(x.shape[0]):
        k, flip = int(rng.integers(4)), bool(rng.integers(2))
        a, b = torch.rot90(x[i], k, dims=(1, 2)), torch.rot90(y[i], k, dims=(1, 2))
        if flip:
            a, b = torch.flip(a, dims=(1,)), torch.flip(b, dims=(1,))
        xs.append(a)
        ys.append(b)
    return torch.stack(xs).contiguous(), torch.stack(ys).contiguous()


def _loss(model: Autoencoder, recon: torch.Tensor, y: torch.Tensor, near: float, surface_weight: float
          ) -> torch.Tensor:
    """MSE of ``recon`` against the model's target of ``y``, the voxels within ``near`` (m) of the surface weighted
    ``1 + surface_weight`` (normalised by the mean weight)."""
    t = model.target(y)
    err = (recon - t) ** 2
    if surface_weight <= 0:
        return err.mean()
    w = 1.0 + surface_weight * (t.abs() < near).to(err.dtype)
    return (w * err).sum() / w.sum()


def _save_checkpoint(path: Path, model: Autoencoder, opt: torch.optim.Optimizer, step: int, samples: int,
                     cfg: TrainConfig, elapsed: float, cpu_s: float = 0.0) -> None:
    tmp = path.with_suffix(".tmp")
    torch.save({"model": model.state_dict(), "optimizer": opt.state_dict(), "step": step, "samples": samples,
                "elapsed_s": elapsed, "cpu_s": cpu_s, "config": cfg.to_dict(), "torch_rng": torch.get_rng_state()},
               tmp)
    tmp.replace(path)


def _load_config(run_dir: Path, cfg: TrainConfig) -> TrainConfig:
    """A resume keeps the run's settings; ``steps``, ``minutes``, ``cpu_minutes``, ``progress``, the cadences and
    ``threads`` may change."""
    saved = json.loads((run_dir / "config.json").read_text())
    keep = {f.name for f in fields(TrainConfig)} - {"steps", "minutes", "progress", "threads", "checkpoint_every",
                                                    "eval_every", "log_every", "data", "run_dir", "cpu_minutes"}
    merged = {**cfg.to_dict(), **{k: v for k, v in saved.items() if k in keep}}
    return TrainConfig(**merged)


def train(cfg: TrainConfig, *, resume: bool = False) -> dict[str, Any]:
    """Train (or, with ``resume``, continue) the run ``cfg.run_dir`` up to ``cfg.steps`` steps (or ``minutes``).

    Returns ``{"step", "samples", "loss", "elapsed_s", "samples_per_s", "weights", "metrics", "stopped"}``
    (``stopped``: ``"steps"``, ``"minutes"``, ``"cpu_minutes"`` or ``"interrupted"``). ValueError for data of another
    grid.
    """
    from torch.utils.tensorboard import SummaryWriter
    from tqdm import tqdm

    run_dir = Path(cfg.run_dir)
    ckpt_path = run_dir / CHECKPOINT
    if resume:
        if not ckpt_path.is_file():
            raise FileNotFoundError(f"expected a checkpoint to resume at {ckpt_path}, got none")
        cfg = _load_config(run_dir, cfg)
    elif ckpt_path.exists():
        raise FileExistsError(f"{ckpt_path} exists: resume it (resume=True, --resume) or choose a new run folder")
    run_dir.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.threads)
    train_set = CAEDataset(cfg.data, "train", noise_std=cfg.noise_std, noise_seed=cfg.seed, limit=cfg.train_limit)
    val_set = CAEDataset(cfg.data, "val")
    if train_set.grid_shape != GRID_SHAPE:
        raise ValueError(f"expected data on a {list(GRID_SHAPE)} grid (the CAE's), got {list(train_set.grid_shape)}")
    if len(train_set) == 0:
        raise ValueError(f"expected training states in {cfg.data}, got none")
    torch.manual_seed(cfg.seed)
    spacing = float(train_set.grid().spacing.max())
    model = make_model(cfg.arch, cfg.latent, truncation=None if cfg.truncation_voxels is None else
                       cfg.truncation_voxels * spacing)
    opt = make_optimizer(cfg, model.parameters())
    step = samples = 0
    elapsed0 = cpu0 = 0.0
    if resume:
        blob = torch.load(ckpt_path, map_location="cpu", weights_only=True)
        model.load_state_dict(blob["model"])
        opt.load_state_dict(blob["optimizer"])
        step, samples, elapsed0 = int(blob["step"]), int(blob["samples"]), float(blob["elapsed_s"])
        cpu0 = float(blob.get("cpu_s", 0.0))
        torch.set_rng_state(blob["torch_rng"])
        _rewrite_upto(run_dir / "train.csv", TRAIN_FIELDS, step)
        _rewrite_upto(run_dir / "val.csv", VAL_FIELDS, step)
        logger.info("resuming %s at step %d (%d samples)", run_dir, step, samples)
    (run_dir / "config.json").write_text(json.dumps(cfg.to_dict(), indent=1))
    writer = SummaryWriter(str(run_dir / "tb"), purge_step=step if resume else None)
    near = NEAR_VOXELS * spacing
    per_epoch = len(_batches(len(train_set), cfg.batch_size, cfg.seed, 0))
    model.train()
    t_start = time.perf_counter()
    deadline = None if cfg.minutes is None else t_start + 60.0 * cfg.minutes
    cpu_start = time.process_time()
    cpu_deadline = None if cfg.cpu_minutes is None else 60.0 * cfg.cpu_minutes - cpu0
    bar = tqdm(total=cfg.steps, initial=min(step, cfg.steps), desc=f"cae{cfg.latent} {cfg.optimizer}", unit="step",
               disable=not cfg.progress)
    stopped = "steps"
    loss_v = math.nan
    window: list[float] = []
    t_log, s_log = time.perf_counter(), samples

    def elapsed() -> float:
        return elapsed0 + time.perf_counter() - t_start

    def cpu() -> float:
        return cpu0 + time.process_time() - cpu_start

    def validate() -> dict[str, float]:
        m = evaluate_model(model, val_set, cfg.val_count, cfg.batch_size)
        if m:
            _append(run_dir / "val.csv", VAL_FIELDS, {"step": step, **{k: f"{v:.6g}" for k, v in m.items()},
                                                      "cpu_s": f"{cpu():.1f}"})
            for k in ("val_mse", "val_near_mae_mm", "val_iou"):
                writer.add_scalar(k.replace("val_", "val/"), m[k], step)
        return m

    metrics: dict[str, float] = {}
    try:
        while step < cfg.steps:
            if deadline is not None and time.perf_counter() > deadline:
                stopped = "minutes"
                break
            if cpu_deadline is not None and time.process_time() - cpu_start > cpu_deadline:
                stopped = "cpu_minutes"
                break
            epoch, pos = divmod(step, per_epoch)
            idx = _batches(len(train_set), cfg.batch_size, cfg.seed, epoch)[pos]
            train_set.set_epoch(epoch)
            x, y = train_set.batch(idx.tolist())
            if cfg.augment:  # drawn per step, so that a resumed run turns as an uninterrupted one
                x, y = augment_batch(x, y, np.random.default_rng([cfg.seed, step, 34]))
            recon, _ = model(x)
            loss = _loss(model, recon, y, near, cfg.surface_weight)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            step += 1
            samples += len(idx)
            loss_v = float(loss.detach())
            if not math.isfinite(loss_v):
                raise FloatingPointError(f"the loss is {loss_v} at step {step}: lower the learning rate")
            window.append(loss_v)
            bar.update(1)
            bar.set_postfix(loss=f"{loss_v:.3g}")
            if step % cfg.log_every == 0 or step == cfg.steps:
                now = time.perf_counter()
                rate = (samples - s_log) / max(now - t_log, 1e-9)
                mean = float(np.mean(window))
                _append(run_dir / "train.csv", TRAIN_FIELDS,
                        {"step": step, "samples": samples, "epoch": epoch, "loss": f"{mean:.6g}",
                         "lr": f"{opt.param_groups[0]['lr']:.6g}", "elapsed_s": f"{elapsed():.2f}",
                         "samples_per_s": f"{rate:.3f}"})
                writer.add_scalar("train/loss", mean, step)
                writer.add_scalar("train/samples_per_s", rate, step)
                window, t_log, s_log = [], now, samples
            if step % cfg.eval_every == 0 and step < cfg.steps:
                metrics = validate()
            if step % cfg.checkpoint_every == 0:
                _save_checkpoint(ckpt_path, model, opt, step, samples, cfg, elapsed(), cpu())
    except KeyboardInterrupt:
        stopped = "interrupted"
        logger.warning("interrupted at step %d: checkpoint saved; continue with resume (--resume)", step)
    finally:
        bar.close()
    if window:  # the steps since the last log row
        _append(run_dir / "train.csv", TRAIN_FIELDS,
                {"step": step, "samples": samples, "epoch": step // per_epoch, "loss": f"{np.mean(window):.6g}",
                 "lr": f"{opt.param_groups[0]['lr']:.6g}", "elapsed_s": f"{elapsed():.2f}", "samples_per_s": ""})
    _save_checkpoint(ckpt_path, model, opt, step, samples, cfg, elapsed(), cpu())
    weights = None
    if stopped != "interrupted":
        metrics = validate()
        weights = run_dir / f"cae{cfg.latent}.pt"
        recipe = Recipe.from_dict(train_set.manifest["recipe"])
        z_mean, z_std = latent_stats(model, train_set, count=LATENT_STATS_STATES)
        stats_from = f"{min(len(train_set), LATENT_STATS_STATES)} clean training states of {Path(cfg.data).name}"
        save_weights(model, weights, grid_bounds=train_set.grid_bounds, latent_stats=(z_mean, z_std, stats_from),
                     data_recipe=f"{recipe.describe()}; data {Path(cfg.data).name} (manifest sha256 "
                                 f"{manifest_sha256(cfg.data)[:16]}, {len(train_set)} training states, seed "
                                 f"{train_set.manifest['splits']['train']['seed']}); trained {step} steps of "
                                 f"{cfg.optimizer} lr {cfg.learning_rate:g} batch {cfg.batch_size}; {cfg.arch} arch"
                                 + (f", SDF truncated at {cfg.truncation_voxels:g} voxels" if cfg.truncation_voxels
                                    else "")
                                 + (f", surface weight {cfg.surface_weight:g}" if cfg.surface_weight else "")
                                 + (", turns and mirrors" if cfg.augment else ""),
                     seed=cfg.seed, metrics={**metrics, "steps": float(step), "samples": float(samples)})
    writer.close()
    total = elapsed()
    out = {"step": step, "samples": samples, "loss": loss_v, "elapsed_s": total, "cpu_s": cpu(),
           "samples_per_s": samples / total if total > 0 else None, "weights": None if weights is None else
           str(weights), "metrics": metrics, "stopped": stopped}
    (run_dir / "summary.json").write_text(json.dumps(out, indent=1))
    return out
