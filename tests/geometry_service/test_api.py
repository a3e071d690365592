"""The service over real HTTP (uvicorn on a free loopback port): each route, and bad input -> 422, never 500."""

from __future__ import annotations

import base64
import io
import json
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
import trimesh

from geometry_service.config import Settings
from geometry_service.lib.mesh import from_manifold
from geometry_service.main import create_app
from tests.geometry_service.conftest import BLOCK, block_state
from tests.support.server import running_server

DOWN_POSE = {"position": [0.0, 0.0, BLOCK + BLOCK / 2 - 0.02], "quaternion": [1.0, 0.0, 0.0, 0.0]}


def mesh_json(vertices: np.ndarray, faces: np.ndarray) -> dict[str, Any]:
    return {"vertices": vertices.tolist(), "faces": faces.tolist()}


STATE = mesh_json(*block_state().mesh())


@pytest.fixture(scope="module")
def client() -> Iterator[httpx.Client]:
    app = create_app(Settings(max_vertices=5000, max_faces=10000))
    with running_server(app) as url, httpx.Client(base_url=url, timeout=30) as c:
        yield c


def test_printability_route(client: httpx.Client) -> None:
    r = client.post("/printability", json={"state": STATE, "pose": DOWN_POSE, "rotation": 0.3})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["printable"] and body["reason"] == "ok" and 0 < body["ratio"] < 1
    seg = body["segment"]
    assert trimesh.Trimesh(seg["vertices"], seg["faces"]).volume == pytest.approx(body["segment_volume"], rel=1e-6)


def test_state_cache_keeps_answers_apart(client: httpx.Client) -> None:
    """The service caches solids by content: a different state must still get its own answer."""
    req = {"pose": DOWN_POSE, "include_segment": False}
    low = client.post("/printability", json={"state": STATE, **req}).json()
    tall = mesh_json(*block_state((BLOCK, BLOCK, 0.2)).mesh())
    buried = client.post("/printability", json={"state": tall, **req}).json()
    again = client.post("/printability", json={"state": STATE, **req}).json()
    assert low == again and low["printable"]
    assert buried["intersection_volume"] > low["intersection_volume"]


def test_not_printable_reason_at_top_level(client: httpx.Client) -> None:
    far = {**DOWN_POSE, "position": [0.0, 0.0, 1.0]}
    body = client.post("/toolpath", json={"state": STATE, "pose": far}).json()
    assert (body["printable"], body["reason"], body["ratio"], body["waypoints"]) == (False, "no_intersection", 0, [])


def test_toolpath_route(client: httpx.Client) -> None:
    r = client.post("/toolpath", json={"state": STATE, "pose": DOWN_POSE, "layer_height": 0.005,
                                       "include_segment": False})
    assert r.status_code == 200, r.text
    body = r.json()
    wp = np.asarray(body["waypoints"])
    assert body["printable"] and body["segment"] is None
    layers = np.asarray(body["layer"])
    assert np.allclose(wp[0], DOWN_POSE["position"]) and layers[0] == layers[-1] == -1
    assert np.allclose(wp[-1, :2], wp[-2, :2]) and wp[-1, 2] > wp[-2, 2]  # off the last bead straight up
    zs = [wp[layers == k, 2] for k in range(body["layer_count"])]
    assert all(np.ptp(z) < 1e-9 for z in zs) and np.allclose(np.diff([z[0] for z in zs]), 0.005)
    assert body["print_time"] > body["extrude_length"] / body["feed_rate"] > 0


def test_union_route(client: httpx.Client) -> None:
    other = block_state(centre=(0.05, 0.0, 0.06))
    body = client.post("/union", json={"state": STATE, "segment": mesh_json(*other.mesh())}).json()
    overlap = (block_state().solid ^ other.solid).volume()
    assert body["volume"] == pytest.approx(2 * BLOCK**3 - overlap, rel=1e-9)


def test_sdf_route(client: httpx.Client) -> None:
    req = {"state": STATE, "bounds": [[-0.1, -0.1, -0.05], [0.1, 0.1, 0.15]], "shape": [8, 8, 9]}
    body = client.post("/sdf", json=req).json()
    values = np.frombuffer(base64.b64decode(body["values"]), dtype="<f4").reshape(body["shape"])
    assert values.shape == (8, 8, 9) and values.min() < 0 < values.max()
    listed = client.post("/sdf", json={**req, "encoding": "list"}).json()
    assert np.allclose(np.asarray(listed["values"]).reshape(8, 8, 9), values)


def test_measure_route(client: httpx.Client) -> None:
    body = client.post("/measure", json={"state": STATE, "point": [0, 0, 0.5], "pose": DOWN_POSE}).json()
    assert body["height"] == pytest.approx(BLOCK) and body["distance"] == pytest.approx(0.5 - BLOCK)
    assert body["covered_area"] == pytest.approx(0, abs=1e-6) and body["tilt"] == pytest.approx(0, abs=1e-9)


def test_export_route(client: httpx.Client) -> None:
    path = client.post("/toolpath", json={"state": STATE, "pose": DOWN_POSE, "include_segment": False}).json()
    tp = {"waypoints": path["waypoints"], "extrude": path["extrude"], "layer": path["layer"],
          "quaternion": path["quaternion"]}
    for fmt in ("stl", "obj", "ply", "glb", "3dm", "csv"):
        r = client.post("/export", json={"format": fmt, "state": STATE, "toolpath": tp if fmt != "stl" else None})
        assert r.status_code == 200, (fmt, r.text)
        assert r.content and "attachment" in r.headers["content-disposition"]
    stl = client.post("/export", json={"format": "stl", "state": STATE}).content
    loaded: Any = trimesh.load(io.BytesIO(stl), file_type="stl")
    assert loaded.volume == pytest.approx(BLOCK**3, rel=1e-5)


def _broken(kind: str) -> dict[str, Any]:
    v, f = from_manifold(block_state().solid)
    if kind == "open":
        f = f[:-1]
    elif kind == "non_manifold":
        f = np.vstack([f, f[:1]])
    elif kind == "degenerate":
        f = np.vstack([f, [[0, 0, 1]]])
    elif kind == "empty":
        v, f = v[:0], f[:0]
    elif kind == "bad_index":
        f = f.copy()
        f[0, 0] = 999
    return mesh_json(v, f)


@pytest.mark.parametrize(("kind", "message"), [
    ("open", "watertight"), ("non_manifold", "manifold"), ("degenerate", "degenerate"), ("empty", "non-empty"),
    ("bad_index", "indices"),
])
@pytest.mark.parametrize("route", ["/printability", "/toolpath", "/measure"])
def test_bad_meshes_are_422(client: httpx.Client, route: str, kind: str, message: str) -> None:
    body: dict[str, Any] = {"state": _broken(kind)}
    if route != "/measure":
        body["pose"] = DOWN_POSE
    r = client.post(route, json=body)
    assert r.status_code == 422, r.text
    assert message in r.json()["detail"]


def test_nan_vertex_is_422(client: httpx.Client) -> None:
    verts = [list(v) for v in STATE["vertices"]]
    verts[3][1] = float("nan")
    raw = json.dumps({"state": {"vertices": verts, "faces": STATE["faces"]}, "pose": DOWN_POSE})
    assert "NaN" in raw  # JSON has no NaN, but Python's parser accepts the literal: the service must refuse it
    r = client.post("/printability", content=raw, headers={"content-type": "application/json"})
    assert r.status_code == 422, r.text
    assert "finite" in r.json()["detail"]


def test_over_large_mesh_is_422(client: httpx.Client) -> None:
    big = trimesh.creation.icosphere(subdivisions=5)  # 10242 vertices > the 5000 of this server's settings
    r = client.post("/measure", json={"state": mesh_json(big.vertices, big.faces)})
    assert r.status_code == 422 and "at most 5000 vertices" in r.json()["detail"]


def test_unknown_export_format_is_422(client: httpx.Client) -> None:
    r = client.post("/export", json={"format": "step", "state": STATE})
    assert r.status_code == 422 and "expected a format in" in r.json()["detail"]


@pytest.mark.parametrize("body", [
    {},
    {"state": STATE},
    {"state": STATE, "pose": {"position": [0, 0], "quaternion": [0, 0, 0, 1]}},
    {"state": STATE, "pose": {"position": [0, 0, 0], "quaternion": [0, 0, 0, 0]}},
    {"state": STATE, "pose": DOWN_POSE, "size": [0.1, -0.1, 0.1]},
    {"state": STATE, "pose": DOWN_POSE, "layer_height": 0},
    {"state": STATE, "pose": DOWN_POSE, "bead_width": 1e-9},
    {"state": STATE, "pose": DOWN_POSE, "rotation": "NaN"},
    {"state": {"vertices": [[0, 0, 0]], "faces": [[0, 0, 0]]}, "pose": DOWN_POSE},
    {"state": {"vertices": [[0, 0, "x"]], "faces": []}, "pose": DOWN_POSE},
    # found by schema fuzzing (test_fuzz.py): lax coercion accepted what the schema forbids, a denormal feed rate
    # gave an infinite print time (null in the JSON)
    {"state": {"vertices": [[0, 0, False]], "faces": []}, "pose": DOWN_POSE},
    {"state": STATE, "pose": {"position": [0, 0, True]}},
    {"state": STATE, "pose": DOWN_POSE, "include_segment": "yes"},
    {"state": STATE, "pose": DOWN_POSE, "feed_rate": 5e-324},
])
def test_malformed_bodies_are_422(client: httpx.Client, body: dict[str, Any]) -> None:
    r = client.post("/toolpath", json=body)
    assert r.status_code == 422, r.text
    assert r.json()["detail"]


def test_bad_sdf_requests_are_422(client: httpx.Client) -> None:
    bad_bounds = client.post("/sdf", json={"state": STATE, "bounds": [[0, 0, 0], [0, 1, 1]]})
    assert bad_bounds.status_code == 422 and "min < max" in bad_bounds.json()["detail"]
    huge = client.post("/sdf", json={"state": STATE, "bounds": [[-1e300, 0, 0], [1e300, 1, 1]], "shape": [4, 4, 4]})
    assert huge.status_code == 422 and "bounds within" in huge.json()["detail"]  # found by tests/.../test_fuzz.py
    far = client.post("/sdf", json={"state": STATE, "bounds": [[5, 5, 5], [6, 6, 6]], "shape": [4, 4, 4]})
    assert far.status_code == 422 and "bounds around the state" in far.json()["detail"]
    near = client.post("/sdf", json={"state": STATE, "bounds": [[0.0, 0.0, 0.0], [1, 1, 1]], "shape": [5, 5, 5]})
    assert near.status_code == 200
    assert np.isfinite(np.frombuffer(base64.b64decode(near.json()["values"]), dtype="<f4")).all()


def test_the_readme_example_file_is_a_valid_toolpath_request(client: httpx.Client) -> None:
    """The README posts examples/toolpath.json verbatim: the file is there, and the service answers it."""
    root = Path(__file__).resolve().parents[2]
    readme = (root / "README.md").read_text()
    files = set(re.findall(r"-d @(\S+)", readme))
    assert files == {"examples/toolpath.json"}
    r = client.post("/toolpath", content=(root / "examples" / "toolpath.json").read_bytes(),
                    headers={"Content-Type": "application/json"})
    assert r.status_code == 200, r.text
    assert r.json()["printable"] and len(r.json()["waypoints"]) > 2
