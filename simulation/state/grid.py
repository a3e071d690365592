"""The printing scene's SDF grid and the SDF of a state on it: one code path for the scene's observation and the
autoencoder's training data (:mod:`simulation.state.data`)."""

from __future__ import annotations

import numpy as np

from geometry_service.lib import Grid, mesh_sdf_grid, native
from geometry_service.lib.sdf_incremental import IncrementalSDF
from simulation.worker.scenes.printing_spec import PrintingConfig


def play_volume_grid(cfg: PrintingConfig) -> Grid:
    """The printing scene's SDF grid: x, y the play field (``field_center`` +- ``field_size / 2``), z from 2 cm
    under the table to ``volume_height``, ``sdf_shape`` points (corners included). ``bounds : (2, 3)``."""
    (fx, fy), (sx, sy) = cfg.field_center, cfg.field_size
    return Grid([[fx - sx / 2, fy - sy / 2, -0.02], [fx + sx / 2, fy + sy / 2, cfg.volume_height]], cfg.sdf_shape)


def state_sdf(vertices: np.ndarray, faces: np.ndarray, grid: Grid) -> np.ndarray:
    """The SDF of a state mesh (``vertices : (n, 3)``, ``faces : (m, 3)``) on ``grid`` -> ``grid.shape`` float32,
    metres, negative inside; an empty mesh gives the grid's diagonal everywhere."""
    if len(faces) == 0:
        diag = float(np.linalg.norm(grid.bounds[1] - grid.bounds[0]))
        return np.full(grid.shape, diag, dtype=np.float32)
    return mesh_sdf_grid(vertices, faces, grid).astype(np.float32)


class StateSDF:
    """The SDF of the printing scene's state on ``grid``, kept up to date between calls where the mesh changed
    (:class:`geometry_service.lib.sdf_incremental.IncrementalSDF`, issue 34) instead of computed whole: the same
    values as :func:`state_sdf` in the band and in sign, beyond it the nearest triangle more often. With
    ``truncation`` (m; an encoder that reads the SDF clamped, :attr:`simulation.state.encoders.Encoder.truncation`)
    the SDF clamped to +-truncation, exact within it and computed only there (the far field never is): the values of
    ``clip(state_sdf, -truncation, truncation)`` wherever :func:`state_sdf` holds the nearest triangle, else the exact
    distance clamped. Without the SDF's C kernel every call is :func:`state_sdf` (clamped with a truncation)."""

    def __init__(self, grid: Grid, truncation: float | None = None) -> None:
        self.grid = grid
        self.truncation = None if truncation is None else float(truncation)
        self._inc = IncrementalSDF(grid, truncation=self.truncation) if native.load() is not None else None

    def __call__(self, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
        """The SDF of the state mesh (``vertices : (n, 3)``, ``faces : (m, 3)``) -> ``grid.shape`` float32, metres,
        negative inside (the grid's diagonal everywhere for an empty mesh), clamped to +-truncation with one."""
        if self._inc is None or len(faces) == 0:
            out = state_sdf(vertices, faces, self.grid)
            t = self.truncation
            return out if t is None else np.clip(out, -t, t)
        return self._inc.update(vertices, faces)

    @property
    def stats(self) -> dict[str, float | str]:
        """What the last call did (``IncrementalSDF.stats``; empty without the kernel)."""
        return {} if self._inc is None else dict(self._inc.stats)
