"""State encoders of case study B (simulation/state): raw, CP and the CAE loader, on real SDFs of grown states.

The SDFs are the geometry library's (``mesh_sdf_grid`` of ``grow_state``) over a 64^3 grid 5 cm around the state.
The CAE tests here save a *randomly initialised* model to a temp file and load it through the encoder; they test
the architecture's shapes and the loader (hash, grid and latent checks), not a trained model (the shipped, trained
weights: ``test_shipped_weights.py``).
"""

from __future__ import annotations

import base64
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from geometry_service.lib.scenarios import grow_state
from geometry_service.lib.sdf import Grid, mesh_sdf_grid
from simulation.state import ENCODERS, CPEncoder, RawEncoder, from_wire, make_encoder

ROOT = Path(__file__).resolve().parents[2]
SHAPE = (64, 64, 64)


def _grown_sdf(seed: int, segments: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """SDF ``(64, 64, 64)`` float32 of a grown state and the grid's bounds ``(2, 3)``."""
    state = grow_state(np.random.default_rng(seed), segments=segments)
    lo, hi = np.asarray(state.solid.bounding_box()).reshape(2, 3)
    bounds = np.stack([lo - 0.05, hi + 0.05])
    return mesh_sdf_grid(*state.mesh(), Grid(bounds, SHAPE)).astype(np.float32), bounds


@pytest.fixture(scope="module")
def grown() -> tuple[np.ndarray, np.ndarray]:
    return _grown_sdf(0)


@pytest.fixture(scope="module")
def sdf(grown: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    return grown[0]


@pytest.fixture(scope="module")
def bounds(grown: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    return grown[1]


@pytest.fixture(scope="module")
def other_sdf() -> np.ndarray:
    return _grown_sdf(1)[0]


def _rel_err(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


# --- raw ---------------------------------------------------------------------------------------------------


def test_raw_round_trip_is_float16_exact_and_compact(sdf: np.ndarray) -> None:
    enc = make_encoder("raw", SHAPE)
    assert isinstance(enc, RawEncoder) and enc.size == 64**3
    z = enc.encode(sdf)
    assert z.shape == (64**3,) and z.dtype == np.float32
    wire = enc.to_wire(z)
    assert wire["encoder"] == "raw" and wire["dtype"] == "float16" and wire["shape"] == [64, 64, 64]
    text = json.dumps(wire)  # JSON-serialisable as it is
    back = from_wire(json.loads(text))
    assert back.shape == SHAPE and back.dtype == np.float32
    np.testing.assert_array_equal(back, sdf.astype(np.float16).astype(np.float32))  # exactly float16's rounding
    assert np.abs(back - sdf).max() <= np.abs(sdf).max() * 2.0**-11  # float16 keeps 11 significant bits
    float_list = json.dumps(sdf.ravel().tolist())
    assert len(text) < 0.75e6 and len(text) < len(float_list) / 5, (len(text), len(float_list))
    np.testing.assert_array_equal(enc.decode(z), sdf)


def test_raw_refuses_values_float16_cannot_hold() -> None:
    enc = RawEncoder((4, 4, 4))
    with pytest.raises(ValueError, match="float16"):
        enc.to_wire(np.full(64, 1e5, dtype=np.float32))


def test_encode_checks_the_grid(sdf: np.ndarray) -> None:
    enc = make_encoder("raw", SHAPE)
    with pytest.raises(ValueError, match=r"expected an SDF of shape \(64, 64, 64\), got \(32, 64, 64\)"):
        enc.encode(sdf[:32])
    bad = sdf.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        enc.encode(bad)


# --- CP ----------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("name", "size"), [("cp1", 192), ("cp4", 768), ("cp12", 2304)])
def test_cp_sizes(sdf: np.ndarray, name: str, size: int) -> None:
    enc = make_encoder(name, SHAPE)
    assert enc.size == size and enc.describe()["size"] == size
    json.dumps(enc.describe())
    z = enc.encode(sdf)
    assert z.shape == (size,) and z.dtype == np.float32 and np.isfinite(z).all()
    assert enc.decode(z).shape == SHAPE
    wire = enc.to_wire(z)
    assert wire["dtype"] == "float32" and wire["shape"] == [size]
    np.testing.assert_array_equal(from_wire(json.loads(json.dumps(wire)), shape=(size,), encoder=name), z)


def test_cp_is_deterministic(sdf: np.ndarray) -> None:
    a = make_encoder("cp4", SHAPE).encode(sdf)
    b = make_encoder("cp4", SHAPE).encode(sdf.copy())
    np.testing.assert_array_equal(a, b)


def test_cp_factors_are_normalised(sdf: np.ndarray) -> None:
    """Balanced norms across the three factors, max-abs of A and B positive, components by decreasing weight."""
    enc = CPEncoder(4, SHAPE)
    a, b, c = enc.factors(enc.encode(sdf))
    norms = np.stack([np.linalg.norm(f, axis=0) for f in (a, b, c)])
    np.testing.assert_allclose(norms[0], norms[1], rtol=1e-5)
    np.testing.assert_allclose(norms[0], norms[2], rtol=1e-5)
    assert np.all(np.diff(norms[0]) <= 1e-6)
    for f in (a, b):
        assert np.all(f[np.argmax(np.abs(f), axis=0), np.arange(4)] > 0)


def test_cp_error_decreases_with_rank(sdf: np.ndarray, other_sdf: np.ndarray) -> None:
    for grid in (sdf, other_sdf):
        errs = []
        for name in ("cp1", "cp4", "cp12"):
            enc = make_encoder(name, SHAPE)
            errs.append(_rel_err(enc.decode(enc.encode(grid)), grid))
        assert errs[0] > errs[1] > errs[2], errs
        assert errs[2] < 0.1, errs  # measured 0.04-0.06 on grown states
    z0, z1 = (make_encoder("cp4", SHAPE).encode(g) for g in (sdf, other_sdf))
    assert not np.allclose(z0, z1)


def test_cp4t_is_cp4_of_the_sdf_truncated_at_3_voxels(sdf: np.ndarray, bounds: np.ndarray) -> None:
    """``cp4t`` (issue 34): CP-4 of ``clip(sdf, -t, t)``, t 3 of the grid's largest voxel edges, stated in its
    truncation and parameters; the caller's SDF left as it was; an already clamped SDF gives the same values."""
    enc = make_encoder("cp4t", SHAPE, grid_bounds=bounds)
    t = 3 * float(((bounds[1] - bounds[0]) / (np.asarray(SHAPE) - 1)).max())
    assert enc.name == "cp4t" and enc.size == 768 and enc.truncation == pytest.approx(t)
    assert enc.describe()["parameters"]["truncation"] == enc.truncation and json.dumps(enc.describe())
    assert make_encoder("cp4", SHAPE).truncation is None and "truncation" not in make_encoder("cp4").parameters()
    assert np.abs(sdf).max() > 2 * t  # the test's grid has a far field to clamp
    before = sdf.copy()
    z = enc.encode(sdf)
    np.testing.assert_array_equal(sdf, before)
    ft = np.float32(enc.truncation)
    clamped = np.clip(sdf, -ft, ft)
    np.testing.assert_array_equal(z, make_encoder("cp4", SHAPE).encode(clamped))
    np.testing.assert_array_equal(z, enc.encode(clamped))
    r = enc.decode(z)
    # it reconstructs the clamped SDF better than cp4 (of the whole SDF) does, clamped alike
    cp4 = make_encoder("cp4", SHAPE)
    assert _rel_err(r, clamped) < _rel_err(np.clip(cp4.decode(cp4.encode(sdf)), -ft, ft), clamped)
    wire = json.loads(json.dumps(enc.to_wire(z)))
    np.testing.assert_array_equal(from_wire(wire, shape=(768,), encoder="cp4t"), z)


def test_cp4t_needs_the_grid_extent() -> None:
    with pytest.raises(ValueError, match="cp4t: expected grid_bounds"):
        make_encoder("cp4t", SHAPE)
    with pytest.raises(ValueError, match="expected grid_bounds"):
        make_encoder("cp4t", SHAPE, grid_bounds=[[0, 0, 0], [1, 1, 0]])
    with pytest.raises(ValueError, match="truncation"):
        CPEncoder(4, SHAPE, truncation=0.0)


def test_cp_low_rank_grids(monkeypatch: pytest.MonkeyPatch) -> None:
    """A grid of lower rank than asked (a half-space: rank 1) still encodes; a singular ALS step is retried."""
    z = np.linspace(-0.1, 0.3, 64, dtype=np.float32)
    plane = np.broadcast_to(z, SHAPE).copy()
    enc = CPEncoder(4, SHAPE)
    assert _rel_err(enc.decode(enc.encode(plane)), plane) < 1e-3

    import simulation.state.encoders as encoders

    real = encoders.cp_als
    calls: list[float] = []

    def singular_once(*args: Any, l2_reg: float = 0.0) -> Any:
        calls.append(l2_reg)
        if len(calls) == 1:
            raise np.linalg.LinAlgError("Singular matrix")
        return real(*args, l2_reg=l2_reg)

    monkeypatch.setattr(encoders, "cp_als", singular_once)
    assert np.isfinite(enc.encode(plane)).all()
    assert len(calls) == 2 and calls[0] == 0.0 and calls[1] > 0


@pytest.mark.parametrize("rank", [4, 12])
@pytest.mark.parametrize("tol", [0.0, 1e-5, 1e-3])
def test_cp_als_is_tensorlys_parafac(sdf: np.ndarray, rank: int, tol: float) -> None:
    """The encoder's own CP-ALS gives tensorly's factors from the same start (float32 round-off), with and without
    its early stop; and with a ridge."""
    import tensorly as tl
    from tensorly.cp_tensor import CPTensor
    from tensorly.decomposition import parafac

    from simulation.state.encoders import _gram_svd_init, cp_als

    init = _gram_svd_init(sdf, rank)
    for reg in (0.0, 1e-3):
        ours = cp_als(sdf, init, 10, tol, l2_reg=reg)
        with tl.backend_context("numpy"):
            weights, theirs = parafac(sdf, rank, n_iter_max=10, init=CPTensor((None, [f.copy() for f in init])),
                                      tol=tol, l2_reg=reg)
        np.testing.assert_allclose(weights, 1.0)
        for f, g in zip(ours, theirs, strict=True):
            np.testing.assert_allclose(f, g, rtol=2e-3, atol=2e-3 * float(np.abs(g).max()))


@pytest.mark.parametrize("rank", [0, 65, 2.0])
def test_cp_bad_rank(rank: Any) -> None:
    with pytest.raises(ValueError, match="CP rank"):
        CPEncoder(rank, SHAPE)


# --- CAE (architecture and loader; random weights, not a trained model) -------------------------------------


@pytest.mark.parametrize(("latent", "params"), [(144, 1_562_451), (256, 1_659_331)])
def test_cae_shapes_and_parameter_count(latent: int, params: int) -> None:
    import torch

    from simulation.state.cae import CAE

    model = CAE(latent).eval()
    n = model.count_parameters()
    assert n == params and 1.5e6 <= n <= 1.7e6  # "about 1.6M": 1,562,451 (cae144) and 1,659,331 (cae256)
    x = torch.zeros(1, 1, 64, 64, 64)
    sizes = []
    h = x
    for layer in model.conv:
        h = layer(h)
        if isinstance(layer, torch.nn.Conv3d):
            sizes.append(tuple(h.shape[1:]))
    assert sizes == [(32, 31, 31, 31), (64, 14, 14, 14), (6, 6, 6, 6)]
    assert h.flatten(1).shape == (1, 1296)
    z = model.encode(x)
    assert z.shape == (1, latent)
    assert model.decode(z).shape == (1, 1, 64, 64, 64)  # the mirrored decoder really comes back to 64^3


def _save_random(path: Path, latent: int = 144, bounds: np.ndarray | None = None,
                 grid_shape: tuple[int, int, int] = SHAPE) -> Any:
    """A randomly initialised CAE saved as a weights file: for testing the loader only (it is not trained)."""
    import torch

    from simulation.state.cae import CAE, save_weights

    torch.manual_seed(0)
    b = np.array([[-0.3, -0.3, 0.0], [0.3, 0.3, 0.6]]) if bounds is None else bounds
    return save_weights(CAE(latent), path, grid_bounds=b, grid_shape=grid_shape,
                        data_recipe="untrained: random initialisation (loader test)", seed=0, metrics={})


def test_cae_loader_with_random_weights(tmp_path: Path, sdf: np.ndarray, bounds: np.ndarray) -> None:
    """Loads a random (untrained) model through the encoder: checks the loader and the output shapes only."""
    path = tmp_path / "cae144.pt"
    meta = _save_random(path, bounds=bounds)
    enc = make_encoder("cae144", SHAPE, weights=path, grid_bounds=bounds)
    assert enc.size == 144
    z = enc.encode(sdf)
    assert z.shape == (144,) and z.dtype == np.float32 and np.isfinite(z).all()
    np.testing.assert_array_equal(z, enc.encode(sdf))  # eval mode: deterministic
    assert enc.decode(z).shape == SHAPE
    d = enc.describe()
    assert d["name"] == "cae144" and d["weights_sha256"] == meta.weights_sha256 and len(meta.weights_sha256) == 64
    assert d["parameters"]["parameters"] == 1_562_451 and "untrained" in d["parameters"]["data_recipe"]
    json.dumps(d)
    np.testing.assert_array_equal(from_wire(json.loads(json.dumps(enc.to_wire(z)))), z)


def test_cae_hash_mismatch(tmp_path: Path) -> None:
    import torch

    from simulation.state.cae import WeightsError

    path = tmp_path / "w.pt"
    _save_random(path)
    blob = torch.load(path, weights_only=True)
    key = next(iter(blob["state_dict"]))
    blob["state_dict"][key] = blob["state_dict"][key] + 1e-3  # changed after saving, hash left as it was
    torch.save(blob, path)
    with pytest.raises(WeightsError, match=r"sha256 mismatch: expected [0-9a-f]{64} .*, got [0-9a-f]{64}"):
        make_encoder("cae144", SHAPE, weights=path)


def test_cae_grid_mismatch(tmp_path: Path, bounds: np.ndarray) -> None:
    from simulation.state.cae import WeightsError

    path = tmp_path / "w.pt"
    _save_random(path, bounds=bounds)
    with pytest.raises(WeightsError, match="grid mismatch: expected grid bounds"):
        make_encoder("cae144", SHAPE, weights=path, grid_bounds=bounds + 0.01)
    other = tmp_path / "w32.pt"
    _save_random(other, grid_shape=(32, 32, 32))
    with pytest.raises(WeightsError, match=r"grid mismatch: expected grid shape \[64, 64, 64\].*\[32, 32, 32\]"):
        make_encoder("cae144", SHAPE, weights=other)


def test_cae_latent_mismatch_and_bad_files(tmp_path: Path) -> None:
    from simulation.state.cae import WeightsError

    path = tmp_path / "w256.pt"
    _save_random(path, latent=256)
    with pytest.raises(WeightsError, match="expected a CAE of latent size 144"):
        make_encoder("cae144", SHAPE, weights=path)
    with pytest.raises(WeightsError, match="no such file"):
        make_encoder("cae144", SHAPE, weights=tmp_path / "missing.pt")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a torch file")
    with pytest.raises(WeightsError, match="could not read"):
        make_encoder("cae144", SHAPE, weights=junk)


# --- make_encoder, from_wire ---------------------------------------------------------------------------------


def test_make_encoder_unknown_name() -> None:
    with pytest.raises(ValueError, match="expected an encoder name out of") as info:
        make_encoder("pca8", SHAPE)
    for name in ENCODERS:
        assert repr(name) in str(info.value)


def _f16(n: int) -> str:
    return base64.b64encode(np.zeros(n, dtype="<f2").tobytes()).decode()


@pytest.mark.parametrize(
    ("wire", "message"),
    [
        ({"encoder": "cp1", "shape": [192], "dtype": "float32", "values": [0.0] * 191},
         r"expected 192 values \(shape \[192\]\), got 191"),
        ({"encoder": "raw", "shape": [4, 4, 4], "dtype": "float16", "base64": _f16(63)},
         r"expected 128 bytes \(64 float16 values of shape \[4, 4, 4\]\), got 126"),
        ({"encoder": "raw", "shape": [4, 4, 4], "dtype": "float16", "base64": "%%%not base64"},
         "expected valid base64"),
        ({"encoder": "raw", "shape": [4, 4, 4], "dtype": "float64", "base64": _f16(64)},
         "expected dtype 'float16' or 'float32', got 'float64'"),
        ({"encoder": "raw", "shape": [4, 4, 4], "dtype": "float16", "values": [0.0] * 64},
         "expected 'base64' as a string for dtype float16"),
        ({"encoder": "cp1", "shape": [2], "dtype": "float32", "values": [0.0, "1"]}, "expected numbers"),
        ({"encoder": "cp1", "shape": [2], "dtype": "float32", "values": [0.0, True]}, "expected numbers"),
        ({"encoder": "cp1", "shape": [2], "dtype": "float32", "values": [0.0, float("nan")]}, "finite"),
        ({"encoder": "cp1", "shape": [-2], "dtype": "float32", "values": []}, "positive integers"),
        ({"encoder": "cp1", "dtype": "float32", "values": []}, "positive integers"),
        ({"shape": [1], "dtype": "float32", "values": [0.0]}, "'encoder' as a string"),
        ([0.0, 1.0], "expected a dict"),
    ],
    ids=["short-list", "short-bytes", "bad-base64", "bad-dtype", "no-base64", "string", "bool", "nan",
         "negative-shape", "no-shape", "no-encoder", "not-a-dict"],
)
def test_from_wire_bad_inputs(wire: Any, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        from_wire(wire)


def test_from_wire_checks_what_the_caller_expects() -> None:
    wire = {"encoder": "cp1", "shape": [2], "dtype": "float32", "values": [0.5, -1.0]}
    np.testing.assert_array_equal(from_wire(wire), np.array([0.5, -1.0], dtype=np.float32))
    with pytest.raises(ValueError, match=r"expected shape \[192\], got \[2\]"):
        from_wire(wire, shape=(192,))
    with pytest.raises(ValueError, match="expected encoder 'cp4', got 'cp1'"):
        from_wire(wire, encoder="cp4")


def test_raw_and_cp_workers_do_not_load_torch() -> None:
    """A worker with the raw or a CP encoder imports neither torch nor tensorly, and stays small."""
    code = (
        "import sys, numpy as np, psutil\n"
        "from simulation.state import make_encoder\n"
        "make_encoder('raw').encode(np.zeros((64, 64, 64), np.float32))\n"
        "assert 'tensorly' not in sys.modules and 'torch' not in sys.modules\n"
        "x = np.add.outer(np.add.outer(np.arange(64.0), np.arange(64.0)), np.arange(64.0)).astype(np.float32)\n"
        "make_encoder('cp4').encode(x)\n"
        "assert 'torch' not in sys.modules and 'tensorly' not in sys.modules, 'torch or tensorly loaded'\n"
        "print(psutil.Process().memory_info().rss)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert int(out.stdout.split()[-1]) < 150 * 2**20  # measured about 85 MB


# --- heights ----------------------------------------------------------------------------------------------


def test_heights_reads_the_tops_of_boxes_where_they_stand() -> None:
    from geometry_service.lib.sdf import boxes_sdf_grid

    grid = Grid([[-0.25, -0.25, -0.02], [0.25, 0.25, 0.5]], (64, 64, 64))
    frames = np.tile(np.eye(4), (2, 1, 1))
    frames[0, :3, 3] = [-0.1, 0.1, 0.045]  # a 9 cm block on the table
    frames[1, :3, 3] = [0.12, -0.08, 0.15]  # a 30 cm column
    sdf = boxes_sdf_grid(np.array([[0.09, 0.09, 0.09], [0.06, 0.06, 0.3]]), frames, grid)
    enc = make_encoder("heights16", (64, 64, 64), grid_bounds=grid.bounds)
    z = enc.encode(sdf).reshape(16, 16)
    assert enc.size == 256 and z.shape == (16, 16)

    def cell(x: float, y: float) -> tuple[int, int]:
        return int((x + 0.25) / 0.5 * 16), int((y + 0.25) / 0.5 * 16)

    assert z[cell(-0.1, 0.1)] == pytest.approx(0.09, abs=1e-3)  # the block's top, to a fraction of a voxel
    assert z[cell(0.12, -0.08)] == pytest.approx(0.30, abs=1e-3)
    assert z[cell(0.2, 0.2)] == 0.0 and z[cell(-0.2, -0.2)] == 0.0  # nothing stands there: the table
    assert np.count_nonzero(z) < 30  # two footprints of 3 x 3 and 2 x 2 cells, and their edges
    assert z.max() == z[cell(0.12, -0.08)]  # the tower is the largest value, where it stands


def test_heights_from_the_mesh_reads_the_same_tops_as_from_the_sdf() -> None:
    """The printing scene's path (``encode_mesh``: a ray per voxel column, no SDF) against ``encode`` of the mesh's
    own SDF: every cell that stands in the SDF's reading stands in the mesh's (and a sliver's few more), their tops
    agree to half a voxel, and flat tops read exactly."""
    import functools

    from geometry_service.lib import Grid as GeoGrid
    from geometry_service.lib import mesh_sdf_grid
    from geometry_service.lib.booleans import union
    from geometry_service.lib.mesh import box, from_manifold

    bounds = [[-0.25, -0.25, -0.02], [0.25, 0.25, 0.5]]
    frames = np.tile(np.eye(4), (3, 1, 1))
    frames[0, :3, 3] = [-0.1, 0.1, 0.045]  # a 9 cm block on the table
    frames[1, :3, 3] = [0.12, -0.08, 0.15]  # a 30 cm column
    frames[2, :3, :3] = [[np.cos(0.4), 0, np.sin(0.4)], [0, 1, 0], [-np.sin(0.4), 0, np.cos(0.4)]]
    frames[2, :3, 3] = [-0.1, -0.12, 0.06]  # a tilted slab: its top is no voxel layer
    sizes = [[0.09, 0.09, 0.09], [0.06, 0.06, 0.3], [0.12, 0.08, 0.04]]
    v, f = from_manifold(functools.reduce(union, [box(np.array(sz), fr) for sz, fr in zip(sizes, frames, strict=True)]))
    enc = make_encoder("heights16", (64, 64, 64), grid_bounds=bounds)
    assert not enc.needs_sdf
    from_mesh = enc.encode_mesh(v, f).reshape(16, 16)
    from_sdf = enc.encode(mesh_sdf_grid(v, f, GeoGrid(bounds, (64, 64, 64)))).reshape(16, 16)

    def cell(x: float, y: float) -> tuple[int, int]:
        return int((x + 0.25) / 0.5 * 16), int((y + 0.25) / 0.5 * 16)

    assert from_mesh[cell(-0.1, 0.1)] == pytest.approx(0.09, abs=1e-9)  # exact, not to a fraction of a voxel
    assert from_mesh[cell(0.12, -0.08)] == pytest.approx(0.30, abs=1e-9)
    assert from_mesh[cell(0.2, 0.2)] == 0.0
    both = (from_mesh > 0) & (from_sdf > 0)
    assert both.sum() >= 30 and np.all(from_mesh[from_sdf > 0] > 0)  # what the SDF reads, the mesh reads
    assert np.abs(from_mesh[both] - from_sdf[both]).max() < 0.5 * (0.52 / 63)  # half a voxel in z
    # the slab's low edge: columns that meet it between two voxel layers stand only for the mesh's reading
    only_mesh = np.argwhere((from_mesh > 0) & (from_sdf == 0))
    assert 0 < len(only_mesh) <= 3 and all(i < cell(-0.1, -0.12)[0] for i, _ in only_mesh)


def test_heights_refuses_what_it_cannot_read() -> None:
    with pytest.raises(ValueError, match="grid_bounds"):
        make_encoder("heights16", (64, 64, 64))
    with pytest.raises(ValueError, match="divides"):
        make_encoder("heights16", (60, 60, 60), grid_bounds=[[0, 0, 0], [1, 1, 1]])
    enc = make_encoder("heights16", (64, 64, 64), grid_bounds=[[0, 0, 0], [1, 1, 1]])
    with pytest.raises(NotImplementedError):
        enc.decode(np.zeros(256))
