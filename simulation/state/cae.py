"""The paper's convolutional autoencoder (CAE) of 64^3 SDFs (3.2, "State compression R2"), and its weights files.

Architecture (shapes as measured for one grid, ``(channels, depth, height, width)``; kernel 4, stride 2,
padding 0 throughout)::

    encoder  (1, 64^3)
             Conv3d(1 -> 32)            + BatchNorm3d + ReLU   (32, 31^3)
             Conv3d(32 -> 64)           + BatchNorm3d + ReLU   (64, 14^3)
             Conv3d(64 -> 6)            + BatchNorm3d + ReLU   (6, 6^3)  flattened: 1296
             Linear(1296 -> 432) + ReLU, Linear(432 -> latent)              the bottleneck: the state (144 or 256)
    decoder  Linear(latent -> 432) + ReLU, Linear(432 -> 1296) + ReLU  ->  (6, 6^3)
             ConvTranspose3d(6 -> 64)                       + BatchNorm3d + ReLU   (64, 14^3)
             ConvTranspose3d(64 -> 32, output_padding=1)    + BatchNorm3d + ReLU   (32, 31^3)
             ConvTranspose3d(32 -> 1)                                              (1, 64^3)   the SDF, linear

The paper gives three conv layers of "grid size 64, 32 and 16" and fully connected layers of 1296, 432 and 144
units. With kernel 4 and stride 2, padding 1 gives 64 -> 32 -> 16 -> 8, and 8^3 x C = 1296 has no integer C;
padding 0 gives 64 -> 31 -> 14 -> 6 and 6^3 x 6 = 1296, the paper's first width: so padding 0 and 6 channels
out of the last conv. The transposed convs come back as 6 -> 14 -> 30 without help; ``output_padding=1`` on the
middle one gives 31 and then 64. The hidden channels (32, 64) are not in the paper; they give 1,562,451
parameters for latent 144 and 1,659,331 for 256 (the "about 1.6M" of the issue). The last layer has no batch
norm and no ReLU, since an SDF is signed.

Beside it (issue 34), ``arch="strided"`` (:class:`StridedCAE`): four convolutions of kernel 4, stride 2, padding 1
(64 -> 32 -> 16 -> 8 -> 4: the paper's "grid size 64, 32 and 16", one more; channels 16, 32, 32, 16: 1024 values
flattened), 0.20 G multiply-adds where the paper's encoder has 0.43 (its second conv, 32 -> 64 channels on 14^3, is
0.36 alone), in layouts oneDNN runs faster per multiply-add (kernel 3 ran 2.4x slower than kernel 4 here), and
transposed convolutions of the same kernel back. Either may be trained on a
*truncated* SDF (``truncation``, metres): the input is clamped to +-truncation and the output is
``truncation * tanh(.)``, so the far field (where any smooth field does well) costs the bottleneck nothing.

Weights files (:func:`save_weights`, :func:`load_weights`): ``torch.save`` of ``{"format", "metadata",
"state_dict"}``, read back with ``weights_only=True`` (no pickled code). The metadata holds the latent size,
channels, the grid (shape and bounds, metres) the model was trained on, the data recipe, the seed, the metrics
and the sha256 of the state dict (:func:`weights_sha256`); loading recomputes the hash and checks the grid and
the latent size against what the caller expects, with a :class:`WeightsError` (a ``ValueError``) otherwise.
The project ships trained weights in ``simulation/state/weights`` (see
:data:`simulation.state.encoders.SHIPPED_WEIGHTS_DIR`).

Latent statistics (issue 30): the raw bottleneck is not scaled for a learner (the shipped CAE-144's values reach
13.5, mean magnitude 4.2, beside object features in [-1, 1], and a policy on it printed nothing). A file may hold
``latent_mean`` and ``latent_std`` (one value per latent unit, of the clean training states' encodings,
:func:`set_latent_stats`; outside the hashed state dict, so the weights' sha256 is unchanged); the ``cae`` encoder
then gives ``(z - mean) / std`` and decodes the inverse.
"""

from __future__ import annotations

import hashlib
import logging
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

logger = logging.getLogger(__name__)

#: the ``format`` field of a weights file
FORMAT = "deepbuilder.cae/1"
#: the grid the architecture takes
GRID_SHAPE: tuple[int, int, int] = (64, 64, 64)
#: hidden channels of the three conv layers (the last gives 6 x 6^3 = 1296 values)
CHANNELS: tuple[int, int, int] = (32, 64, 6)
#: width of the first fully connected layer after the flattened conv output
HIDDEN = 432
#: bounds of a weights file's grid may differ from the scene's by this much (metres)
BOUNDS_ATOL = 1e-6


class WeightsError(ValueError):
    """A CAE weights file that cannot be used: missing, unreadable, changed (hash) or for another grid/latent."""


#: the architectures a weights file may name (``arch``)
ARCHS: tuple[str, ...] = ("paper", "strided")
#: the strided architecture's channels and first fully connected width
STRIDED_CHANNELS: tuple[int, int, int, int] = (16, 32, 32, 16)
STRIDED_HIDDEN = 432


class Autoencoder(nn.Module):
    """What the CAEs share: ``encode``/``decode`` of batches, the numpy ``encode_grid``/``decode_latent`` of one grid,
    the clamp of a truncated model (``truncation``, m, None for the whole SDF) and the parameter count."""

    arch = "paper"

    def __init__(self, latent: int, truncation: float | None) -> None:
        super().__init__()
        if latent < 1:
            raise ValueError(f"expected a positive latent size, got {latent}")
        if truncation is not None and not truncation > 0:
            raise ValueError(f"expected a positive truncation (m) or None, got {truncation}")
        self.latent = int(latent)
        self.truncation = None if truncation is None else float(truncation)
        self.channels: tuple[int, ...] = ()
        self.hidden = 0

    def prepare(self, x: torch.Tensor) -> torch.Tensor:
        """The input as the model sees it: clamped to +-truncation for a truncated model."""
        t = self.truncation
        return x if t is None else x.clamp(-t, t)

    def target(self, sdf: torch.Tensor) -> torch.Tensor:
        """What the model reconstructs of ``sdf``: the same clamp."""
        return self.prepare(sdf)

    def _out(self, raw: torch.Tensor) -> torch.Tensor:
        t = self.truncation
        return raw if t is None else t * torch.tanh(raw / t)

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``x : (B, 1, 64, 64, 64)`` -> (reconstruction ``(B, 1, 64, 64, 64)``, latent ``(B, latent)``)."""
        z = self.encode(x)
        return self.decode(z), z

    def count_parameters(self) -> int:
        """Number of trainable parameters (weights and biases, batch norm's affine ones included)."""
        return sum(p.numel() for p in self.parameters() if p.requires_grad)

    @torch.inference_mode()
    def encode_grid(self, sdf: np.ndarray) -> np.ndarray:
        """``sdf : (64, 64, 64)`` float32 -> ``(latent,)`` float32 (the module must be in eval mode)."""
        x = torch.from_numpy(np.ascontiguousarray(sdf, dtype=np.float32)).view(1, 1, *GRID_SHAPE)
        return self.encode(x)[0].numpy().astype(np.float32)

    @torch.inference_mode()
    def decode_latent(self, z: np.ndarray) -> np.ndarray:
        """``z : (latent,)`` float32 -> ``(64, 64, 64)`` float32 (the module must be in eval mode)."""
        t = torch.from_numpy(np.ascontiguousarray(z, dtype=np.float32)).view(1, self.latent)
        return self.decode(t)[0, 0].numpy().astype(np.float32)


def _block(conv: nn.Module, c: int) -> list[nn.Module]:
    return [conv, nn.BatchNorm3d(c), nn.ReLU()]


class CAE(Autoencoder):
    """The paper's CAE (see the module doc): ``(B, 1, 64, 64, 64)`` SDF -> ``(B, latent)`` -> ``(B, 1, 64, 64, 64)``.

    ``conv`` maps the grid to ``(B, 6, 6, 6, 6)`` (1296 values flattened), ``fc_enc`` those to the latent;
    ``fc_dec`` and ``deconv`` mirror them back.
    """

    arch = "paper"

    def __init__(self, latent: int = 144, channels: Sequence[int] = CHANNELS, hidden: int = HIDDEN,
                 truncation: float | None = None) -> None:
        super().__init__(latent, truncation)
        c1, c2, c3 = (int(c) for c in channels)
        if min(c1, c2, c3) < 1 or hidden < 1:
            raise ValueError(f"expected positive sizes, got latent {latent}, channels {list(channels)}, "
                             f"hidden {hidden}")
        self.channels, self.hidden = (c1, c2, c3), int(hidden)
        self.flat = c3 * 6**3
        self.conv = nn.Sequential(
            *_block(nn.Conv3d(1, c1, 4, stride=2), c1),  # 64 -> 31
            *_block(nn.Conv3d(c1, c2, 4, stride=2), c2),  # 31 -> 14
            *_block(nn.Conv3d(c2, c3, 4, stride=2), c3),  # 14 -> 6
        )
        self.fc_enc = nn.Sequential(nn.Linear(self.flat, hidden), nn.ReLU(), nn.Linear(hidden, self.latent))
        self.fc_dec = nn.Sequential(nn.Linear(self.latent, hidden), nn.ReLU(), nn.Linear(hidden, self.flat), nn.ReLU())
        self.deconv = nn.Sequential(
            *_block(nn.ConvTranspose3d(c3, c2, 4, stride=2), c2),  # 6 -> 14
            *_block(nn.ConvTranspose3d(c2, c1, 4, stride=2, output_padding=1), c1),  # 14 -> 31
            nn.ConvTranspose3d(c1, 1, 4, stride=2),  # 31 -> 64
        )

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """``x : (B, 1, 64, 64, 64)`` -> ``(B, latent)``."""
        return self.fc_enc(self.conv(self.prepare(x)).flatten(1))

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        """``z : (B, latent)`` -> ``(B, 1, 64, 64, 64)``."""
        c3 = self.channels[2]
        return self._out(self.deconv(self.fc_dec(z).view(-1, c3, 6, 6, 6)))


class StridedCAE(Autoencoder):
    """The cheaper encoder (see the module doc): ``(B, 1, 64, 64, 64)`` -> 4 convolutions (kernel 4, stride 2,
    padding 1) to ``(B, c4, 4, 4, 4)`` -> ``Linear(64 c4 -> hidden) + ReLU, Linear(hidden -> latent)``; the decoder
    mirrors it with transposed convolutions (kernel 4, stride 2, padding 1: 4 -> 8 -> 16 -> 32 -> 64)."""

    arch = "strided"

    def __init__(self, latent: int = 144, channels: Sequence[int] = STRIDED_CHANNELS, hidden: int = STRIDED_HIDDEN,
                 truncation: float | None = None) -> None:
        super().__init__(latent, truncation)
        c = tuple(int(v) for v in channels)
        if len(c) != 4 or min(c) < 1 or hidden < 1:
            raise ValueError(f"expected 4 positive channels and a positive hidden width, got {list(channels)}, "
                             f"{hidden}")
        self.channels, self.hidden = c, int(hidden)
        c1, c2, c3, c4 = c
        self.flat = c4 * 4**3
        self.conv = nn.Sequential(
            *_block(nn.Conv3d(1, c1, 4, stride=2, padding=1), c1),  # 64 -> 32
            *_block(nn.Conv3d(c1, c2, 4, stride=2, padding=1), c2),  # 32 -> 16
            *_block(nn.Conv3d(c2, c3, 4, stride=2, padding=1), c3),  # 16 -> 8
            *_block(nn.Conv3d(c3, c4, 4, stride=2, padding=1), c4),  # 8 -> 4
        )
        self.fc_enc = nn.Sequential(nn.Linear(self.flat, hidden), nn.ReLU(), nn.Linear(hidden, self.latent))
        self.fc_dec = nn.Sequential(nn.Linear(self.latent, hidden), nn.ReLU(), nn.Linear(hidden, self.flat), nn.ReLU())
        self.deconv = nn.Sequential(
            *_block(nn.ConvTranspose3d(c4, c3, 4, stride=2, padding=1), c3),  # 4 -> 8
            *_block(nn.ConvTranspose3d(c3, c2, 4, stride=2, padding=1), c2),  # 8 -> 16
            *_block(nn.ConvTranspose3d(c2, c1, 4, stride=2, padding=1), c1),  # 16 -> 32
            nn.ConvTranspose3d(c1, 1, 4, stride=2, padding=1),  # 32 -> 64
        )

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """``x : (B, 1, 64, 64, 64)`` -> ``(B, latent)``."""
        return self.fc_enc(self.conv(self.prepare(x)).flatten(1))

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        """``z : (B, latent)`` -> ``(B, 1, 64, 64, 64)``."""
        return self._out(self.deconv(self.fc_dec(z).view(-1, self.channels[3], 4, 4, 4)))


class _Encode(nn.Module):
    def __init__(self, model: Autoencoder) -> None:
        super().__init__()
        self.model = model

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.model.encode(x)


def frozen_encoder(model: Autoencoder) -> Callable[[np.ndarray], np.ndarray]:
    """``sdf : (64, 64, 64)`` float32 -> ``(latent,)`` float32 as ``model.encode_grid`` (``model`` in eval mode),
    through a TorchScript of the encoder traced at batch 1, frozen (batch norm folded into the convolutions) and
    optimised for inference (oneDNN's layouts): 1.5-2.5 times faster on one core here (issue 34), the same values to
    float32 rounding. Tracing takes about 0.3 s."""
    x0 = torch.zeros(1, 1, *GRID_SHAPE)
    with torch.inference_mode():
        traced = torch.jit.trace(_Encode(model).eval(), x0)
        fast = torch.jit.optimize_for_inference(torch.jit.freeze(traced))

    @torch.inference_mode()
    def encode(sdf: np.ndarray) -> np.ndarray:
        x = torch.from_numpy(np.ascontiguousarray(sdf, dtype=np.float32)).view(1, 1, *GRID_SHAPE)
        return fast(x)[0].numpy().astype(np.float32)

    return encode


def make_model(arch: str = "paper", latent: int = 144, channels: Sequence[int] | None = None,
               hidden: int | None = None, truncation: float | None = None) -> Autoencoder:
    """A fresh model of ``arch`` (``paper`` or ``strided``), its default channels and width unless given."""
    if arch == "paper":
        return CAE(latent, CHANNELS if channels is None else channels, HIDDEN if hidden is None else hidden,
                   truncation)
    if arch == "strided":
        return StridedCAE(latent, STRIDED_CHANNELS if channels is None else channels,
                          STRIDED_HIDDEN if hidden is None else hidden, truncation)
    raise ValueError(f"expected an architecture out of {list(ARCHS)}, got {arch!r}")


@dataclass(frozen=True)
class CAEMetadata:
    """What a weights file says about its model. ``grid_bounds : (2, 3)`` (min, max corners, metres)."""

    latent: int
    grid_shape: tuple[int, int, int]
    grid_bounds: list[list[float]]
    data_recipe: str
    seed: int | None
    weights_sha256: str
    channels: tuple[int, ...] = CHANNELS
    hidden: int = HIDDEN
    metrics: dict[str, float] = field(default_factory=dict)
    parameters: int = 0
    torch_version: str = ""
    format: str = FORMAT
    #: the architecture (``ARCHS``); files from before issue 34 are the paper's
    arch: str = "paper"
    #: the SDF's truncation (m) the model was trained on; None: the whole SDF
    truncation: float | None = None
    #: per latent unit, the mean and standard deviation of the training states' encodings (None: not measured)
    latent_mean: tuple[float, ...] | None = None
    latent_std: tuple[float, ...] | None = None
    latent_stats_from: str = ""

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["grid_shape"], d["channels"] = list(self.grid_shape), list(self.channels)
        for k in ("latent_mean", "latent_std"):
            d[k] = None if d[k] is None else list(d[k])
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: Path) -> CAEMetadata:
        try:
            bounds = np.asarray(d["grid_bounds"], dtype=np.float64)
            if bounds.shape != (2, 3):
                raise ValueError(f"grid_bounds of shape {bounds.shape}, not (2, 3)")
            seed = d.get("seed")
            return cls(latent=int(d["latent"]), grid_shape=_triple(d["grid_shape"]), grid_bounds=bounds.tolist(),
                       data_recipe=str(d["data_recipe"]), seed=None if seed is None else int(seed),
                       weights_sha256=str(d["weights_sha256"]),
                       channels=tuple(int(c) for c in d.get("channels", CHANNELS)),
                       hidden=int(d.get("hidden", HIDDEN)),
                       metrics={str(k): float(v) for k, v in dict(d.get("metrics", {})).items()},
                       parameters=int(d.get("parameters", 0)), torch_version=str(d.get("torch_version", "")),
                       format=str(d.get("format", FORMAT)), arch=str(d.get("arch", "paper")),
                       truncation=None if d.get("truncation") is None else float(d["truncation"]),
                       latent_mean=_stats(d.get("latent_mean"), int(d["latent"]), "latent_mean"),
                       latent_std=_stats(d.get("latent_std"), int(d["latent"]), "latent_std", positive=True),
                       latent_stats_from=str(d.get("latent_stats_from", "")))
        except (KeyError, TypeError, ValueError) as exc:
            raise WeightsError(f"{path}: expected CAE metadata with latent, grid_shape, grid_bounds, data_recipe, "
                               f"seed and weights_sha256, got a bad or missing field ({exc!r})") from None


def _stats(v: Any, latent: int, name: str, positive: bool = False) -> tuple[float, ...] | None:
    """A metadata statistics vector of ``latent`` finite floats (``> 0`` where ``positive``), or None."""
    if v is None:
        return None
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (latent,) or not np.all(np.isfinite(a)) or (positive and not np.all(a > 0)):
        raise ValueError(f"{name}: expected {latent} finite values{' > 0' if positive else ''}, got shape "
                         f"{a.shape}")
    return tuple(float(x) for x in a)


def _triple(v: Any) -> tuple[int, int, int]:
    a, b, c = (int(x) for x in v)
    return a, b, c


def weights_sha256(state_dict: Mapping[str, torch.Tensor]) -> str:
    """sha256 (hex) of a state dict: every entry in key order, as name, dtype, shape and little-endian bytes."""
    h = hashlib.sha256()
    for key in sorted(state_dict):
        t = state_dict[key].detach().cpu().contiguous()
        a = t.numpy()
        a = a.astype(a.dtype.newbyteorder("<"), copy=False)
        h.update(f"{key}\0{a.dtype.str}\0{list(a.shape)}\0".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def save_weights(model: Autoencoder, path: Path | str, *, grid_bounds: Sequence[Sequence[float]] | np.ndarray,
                 data_recipe: str, seed: int | None, metrics: Mapping[str, float] | None = None,
                 grid_shape: Sequence[int] = GRID_SHAPE,
                 latent_stats: tuple[np.ndarray, np.ndarray, str] | None = None) -> CAEMetadata:
    """Write ``model``'s state dict with its metadata (and the sha256 of the weights) to ``path``.

    ``grid_bounds : (2, 3)`` and ``grid_shape`` are the grid the model was trained on; ``data_recipe`` says how
    the training SDFs were made (a model that was not trained must say so here), ``metrics`` its evaluation;
    ``latent_stats`` the latent's ``(mean, std, source)`` (see :func:`set_latent_stats`), if measured.
    """
    bounds = np.asarray(grid_bounds, dtype=np.float64)
    if bounds.shape != (2, 3) or not np.all(bounds[1] > bounds[0]):
        raise ValueError(f"expected grid_bounds (2, 3) with min < max, got {bounds.tolist()}")
    sd = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
    meta = CAEMetadata(latent=model.latent, grid_shape=_triple(grid_shape), grid_bounds=bounds.tolist(),
                       data_recipe=data_recipe, seed=seed, weights_sha256=weights_sha256(sd),
                       channels=tuple(model.channels), hidden=model.hidden, arch=model.arch,
                       truncation=model.truncation,
                       metrics={str(k): float(v) for k, v in (metrics or {}).items()},
                       parameters=model.count_parameters(), torch_version=str(torch.__version__))
    if latent_stats is not None:
        meta = _with_stats(meta, *latent_stats, Path(path))
    torch.save({"format": FORMAT, "metadata": meta.to_dict(), "state_dict": sd}, Path(path))
    logger.info("saved CAE-%d weights to %s (sha256 %s)", model.latent, path, meta.weights_sha256[:12])
    return meta


def set_latent_stats(path: Path | str, mean: Sequence[float] | np.ndarray, std: Sequence[float] | np.ndarray,
                     source: str, out: Path | str | None = None) -> CAEMetadata:
    """Write ``mean, std : (latent,)`` (of encodings, see :func:`simulation.state.train_cae.latent_stats`) into the
    metadata of the weights file ``path`` (to ``out``, default in place); the state dict and its sha256 stay as they
    are. ``source`` says which states they were measured on. :class:`WeightsError` for a bad file or statistics."""
    p = Path(path)
    sd, meta = _read(p)
    new = _with_stats(meta, mean, std, source, p)
    target = p if out is None else Path(out)
    tmp = target.with_name(target.name + ".tmp")
    torch.save({"format": FORMAT, "metadata": new.to_dict(), "state_dict": sd}, tmp)
    tmp.replace(target)  # never a half-written weights file
    return new


def _with_stats(meta: CAEMetadata, mean: Sequence[float] | np.ndarray, std: Sequence[float] | np.ndarray,
                source: str, p: Path) -> CAEMetadata:
    """``meta`` with the latent's statistics, checked; :class:`WeightsError` (naming ``p``) for bad ones."""
    try:
        return replace(meta, latent_mean=_stats(np.asarray(mean).reshape(-1), meta.latent, "latent_mean"),
                                   latent_std=_stats(np.asarray(std).reshape(-1), meta.latent, "latent_std",
                                                     positive=True), latent_stats_from=str(source))
    except ValueError as exc:
        raise WeightsError(f"{p}: {exc}") from None


def read_metadata(path: Path | str) -> CAEMetadata:
    """The metadata of a weights file, its hash checked against its weights (any latent size and grid);
    :class:`WeightsError` otherwise."""
    return _read(Path(path))[1]


def _read(p: Path) -> tuple[dict[str, Any], CAEMetadata]:
    """The state dict and metadata of the weights file ``p``, its hash checked; :class:`WeightsError` otherwise."""
    if not p.is_file():
        raise WeightsError(f"expected a CAE weights file at {p}, got no such file")
    try:
        blob = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises pickle, zip and runtime errors alike
        raise WeightsError(f"{p}: expected a torch weights file, could not read it ({exc})") from None
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        got = blob.get("format") if isinstance(blob, dict) else type(blob).__name__
        raise WeightsError(f"{p}: expected a weights file of format {FORMAT!r} (from save_weights), got {got!r}")
    sd, raw_meta = blob.get("state_dict"), blob.get("metadata")
    if not isinstance(sd, dict) or not isinstance(raw_meta, dict):
        raise WeightsError(f"{p}: expected 'state_dict' and 'metadata' dicts in the file")
    meta = CAEMetadata.from_dict(raw_meta, p)
    digest = weights_sha256(sd)
    if digest != meta.weights_sha256:
        raise WeightsError(f"{p}: weights sha256 mismatch: expected {meta.weights_sha256} (the metadata), got "
                           f"{digest} (the weights): the file was changed or corrupted after it was saved")
    return sd, meta


def load_weights(path: Path | str, *, latent: int, grid_shape: Sequence[int] = GRID_SHAPE,
                 grid_bounds: Sequence[Sequence[float]] | np.ndarray | None = None
                 ) -> tuple[Autoencoder, CAEMetadata]:
    """The model of a weights file, in eval mode, and its metadata; :class:`WeightsError` unless the file reads,
    its hash matches its weights, and it holds a CAE of ``latent`` trained on ``grid_shape`` (and ``grid_bounds :
    (2, 3)`` within ``BOUNDS_ATOL``, when given)."""
    p = Path(path)
    sd, meta = _read(p)
    if meta.latent != latent:
        raise WeightsError(f"{p}: expected a CAE of latent size {latent} (cae{latent}), got one of {meta.latent}")
    want = _triple(grid_shape)
    if meta.grid_shape != want or want != GRID_SHAPE:
        raise WeightsError(f"{p}: grid mismatch: expected grid shape {list(want)} (the scene's; the architecture "
                           f"takes {list(GRID_SHAPE)}), got a model trained on {list(meta.grid_shape)}")
    if grid_bounds is not None:
        b = np.asarray(grid_bounds, dtype=np.float64).reshape(2, 3)
        if not np.allclose(b, meta.grid_bounds, rtol=0.0, atol=BOUNDS_ATOL):
            raise WeightsError(f"{p}: grid mismatch: expected grid bounds {b.tolist()} m (the scene's), got a model "
                               f"trained on {meta.grid_bounds} m")
    try:
        model = make_model(meta.arch, meta.latent, meta.channels, meta.hidden, meta.truncation)
        model.load_state_dict(sd, strict=True)
    except (RuntimeError, ValueError) as exc:
        raise WeightsError(f"{p}: expected the state dict of a {meta.arch} CAE (latent={meta.latent}, channels="
                           f"{list(meta.channels)}), got one that does not fit ({exc})") from None
    model.eval()
    return model, meta
