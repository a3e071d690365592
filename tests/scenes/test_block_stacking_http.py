"""block_stacking through a real instance manager and worker process over HTTP: one act per call, bad
actions answered 422 before they reach the worker, clipping reported, the same seed giving the same run."""

from __future__ import annotations

import io
import math
import zipfile
from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from tests.support.poses import action_at
from tests.support.server import service_process


@pytest.fixture(scope="module")
def manager(tmp_path_factory: pytest.TempPathFactory) -> Iterator[httpx.Client]:
    data = tmp_path_factory.mktemp("manager")
    env = {"DEEPBUILDER_TOKEN": "t", "DEEPBUILDER_MANAGER_DATA_DIR": str(data)}
    with service_process("instance_manager", "DEEPBUILDER_MANAGER_PORT", env, log_path=data / "manager.log") as url, \
            httpx.Client(base_url=url, timeout=60) as client:
        yield client


#: instance id and session -> its lease (the creator's key to call it, and to open the session again)
LEASES: dict[str, str] = {}


def _instance(client: httpx.Client, session: str, config: dict[str, Any] | None = None) -> str:
    mine = {"X-Deepbuilder-Lease": LEASES[session]} if session in LEASES else {}
    r = client.post("/instances", json={"session": session, "scene": "block_stacking", "config": config or {}},
                    headers=mine)
    assert r.status_code in (200, 201), r.text
    LEASES[r.json()["id"]] = LEASES[session] = r.json()["lease"]
    return str(r.json()["id"])


def _call(client: httpx.Client, inst: str, command: str, args: dict[str, Any]) -> httpx.Response:
    return client.post(f"/instances/{inst}/call", json={"command": command, "args": args},
                       headers={"X-Deepbuilder-Lease": LEASES[inst]})


def test_act_over_http(manager: httpx.Client) -> None:
    inst = _instance(manager, "stack-a")
    assert _call(manager, inst, "reset", {"seed": 3}).status_code == 200
    r = _call(manager, inst, "act", {"action": action_at(-0.7, 0.0, 0.06)})
    assert r.status_code == 200, r.text
    info = r.json()["content"]
    assert info["dropped"] and info["block_count"] == 1 and info["collision"] == "none"
    assert len(info["height_field"]) == 12 and all(len(row) == 12 for row in info["height_field"])
    assert max(max(row) for row in info["height_field"]) == pytest.approx(0.08, abs=3e-3)
    r = _call(manager, inst, "act", {"action": [0.0, 1.0, 0.0, 0.0, 0.0, 0.0]})
    assert r.json()["content"]["collision"] == "static"
    clipped = _call(manager, inst, "act", {"action": [0.0, 1.5, 0.0, 0.0, 0.0, -3.0]}).json()["content"]
    assert clipped["clipped"] and clipped["action"] == [0.0, 1.0, 0.0, 0.0, 0.0, -1.0]
    assert r.json().get("fault") is None


@pytest.mark.parametrize("bad", [[0.0] * 5, [0.0] * 7, "NaN", "Infinity"])
def test_bad_actions_are_422(manager: httpx.Client, bad: Any) -> None:
    inst = _instance(manager, "stack-b")
    if isinstance(bad, str):  # JSON has no NaN/Infinity: send the tokens Python's json writes
        body = '{"command": "act", "args": {"action": [0, 0, 0, 0, 0, ' + bad + "]}}"
        r = manager.post(f"/instances/{inst}/call", content=body,
                         headers={"content-type": "application/json", "X-Deepbuilder-Lease": LEASES[inst]})
    else:
        r = _call(manager, inst, "act", {"action": bad})
    assert r.status_code == 422, r.text
    assert r.json()["error"] in ("invalid_args", "malformed_json")
    # the instance is still there and answers
    assert _call(manager, inst, "act", {"action": [0.0] * 6}).status_code == 200


def test_same_seed_same_run_over_http(manager: httpx.Client) -> None:
    actions = [action_at(-0.7, 0.05, 0.3), [0.2, -0.3, 0.5, -0.5, -0.5, 0.1], action_at(-0.72, 0.05, 0.4),
               [0.1, -0.2, 0.4, 0.3, 0.2, -0.5]]
    runs = []
    for session in ("stack-c", "stack-d"):
        inst = _instance(manager, session)
        _call(manager, inst, "reset", {"seed": 9})
        runs.append([_call(manager, inst, "act", {"action": a}).json()["content"] for a in actions])
    for a, b in zip(*runs, strict=True):
        for key in ("collision", "reachable", "height_field", "tower_height_after", "tcp_block_distance", "stuck"):
            assert a[key] == b[key], key
    assert not math.isnan(runs[0][0]["tower_height_after"])


def test_screenshots_per_action_come_back_from_the_images_route(manager: httpx.Client) -> None:
    manager.delete("/instances", headers={"Authorization": "Bearer t"})  # room under max_instances
    inst = _instance(manager, "stack-shots", {"screenshots": True, "screenshot_size": [64, 48]})
    _call(manager, inst, "reset", {"seed": 1})
    names = [_call(manager, inst, "act", {"action": a}).json()["content"]["screenshot"]
             for a in (action_at(-0.7, 0.0, 0.3), [0.0, 1.0, 0.0, 0.0, 0.0, 0.0])]
    z = manager.get(f"/instances/{inst}/images")
    assert z.status_code == 200 and z.headers["content-type"] == "application/zip"
    with zipfile.ZipFile(io.BytesIO(z.content)) as zf:
        assert sorted(zf.namelist()) == sorted(names) and len(set(names)) == 2
        assert zf.read(names[0])[:8] == b"\x89PNG\r\n\x1a\n"
    plain = _instance(manager, "stack-noshots")  # off by default
    assert "screenshot" not in _call(manager, plain, "act", {"action": [0.0] * 6}).json()["content"]
