"""The instance routes against a real manager process and real workers."""

from __future__ import annotations

import io
import zipfile
from collections.abc import Iterator
from typing import Any

import psutil
import pytest

from tests.instance_manager.conftest import AUTH, LEASE, Manager


@pytest.fixture(autouse=True)
def _clean(manager: Manager) -> Iterator[None]:
    yield
    manager.client.delete("/instances", headers=AUTH)


def test_scenes_lists_builtin_and_test_scenes_with_schemas(manager: Manager) -> None:
    body = manager.client.get("/scenes").json()
    names = {s["name"]: s for s in body["scenes"]}
    assert {"block_drop", "crashy"} <= set(names)
    drop = names["block_drop"]
    assert set(drop["commands"]) >= {"reset", "drop", "state", "screenshot", "ping"}
    assert "pose" in drop["commands"]["drop"]["args_schema"]["properties"]
    assert "block_mass" in drop["config_schema"]["properties"]
    unavailable = {u["name"] for u in body["unavailable"]}
    assert not unavailable & set(names)


def test_start_returns_running_instance_with_live_pid(manager: Manager) -> None:
    r = manager.client.post("/instances", json={"session": "s-start", "scene": "crashy"})
    assert r.status_code == 201
    info = manager.remember(r)
    assert info["state"] == "RUNNING" and info["generation"] == 1 and info["restarts"] == 0
    assert isinstance(info["lease"], str) and len(info["lease"]) >= 32
    assert psutil.pid_exists(info["pid"])
    assert info["pid"] in manager.worker_pids()
    got = manager.call(info["id"], "echo", {"value": [1, 2.5, "x"]})
    assert got.status_code == 200
    assert got.json() == {"id": info["id"], "generation": 1,
                          "content": {"value": [1, 2.5, "x"], "pid": info["pid"], "calls": 1}}


def test_list_and_get_show_state_and_resources(manager: Manager) -> None:
    a = manager.start("s-list-a")
    b = manager.start("s-list-b")
    listed = {i["id"]: i for i in manager.client.get("/instances").json()["instances"]}
    assert {a["id"], b["id"]} <= set(listed)
    # heartbeats every 0.05 s: a fresh one shows up (waited for, so a busy box cannot fail it by a late beat)
    info = manager.wait_for(a["id"], lambda i: i["rss_bytes"] > 0 and i["last_heartbeat_age_s"] is not None
                            and i["last_heartbeat_age_s"] < 0.75)
    assert info["session"] == "s-list-a" and info["scene"] == "crashy" and info["uptime_s"] > 0
    assert "lease" not in info and all("lease" not in i for i in listed.values())
    assert manager.client.get("/instances/nope").status_code == 404


def test_same_session_and_scene_reuses_the_live_instance_for_its_holder(manager: Manager) -> None:
    body = {"session": "s-reuse", "scene": "crashy"}
    first = manager.client.post("/instances", json=body)
    assert first.status_code == 201
    lease = {LEASE: first.json()["lease"]}
    again = manager.client.post("/instances", json=body, headers=lease)
    assert again.status_code == 200
    assert again.json()["id"] == first.json()["id"] and again.json()["pid"] == first.json()["pid"]
    assert again.json()["lease"] == first.json()["lease"]
    admin = manager.client.post("/instances", json=body, headers=AUTH)
    assert admin.status_code == 200 and admin.json()["lease"] == first.json()["lease"]
    # someone else (no lease, a wrong one): the session is held; the reply says how to free it, never the lease
    for headers in ({}, {LEASE: "not-the-lease"}):
        held = manager.client.post("/instances", json=body, headers=headers)
        assert held.status_code == 403 and held.json()["error"] == "session_held", held.text
        assert held.json()["instance"] == first.json()["id"] and first.json()["lease"] not in held.text
        for words in ("held", "not known", LEASE, f"DELETE /instances/{first.json()['id']}", "DEEPBUILDER_TOKEN",
                      "idle_timeout_s"):
            assert words in held.json()["detail"], (words, held.json()["detail"])
    wrong_token = manager.client.post("/instances", json=body, headers={"Authorization": "Bearer bad"})
    assert wrong_token.status_code == 401
    other = manager.client.post("/instances", json={"session": "s-reuse", "scene": "block_drop"})
    assert other.status_code == 201 and other.json()["id"] != first.json()["id"]
    assert other.json()["lease"] != first.json()["lease"]
    clash = manager.client.post("/instances", json={**body, "config": {"label": "different"}}, headers=lease)
    assert clash.status_code == 409 and clash.json()["error"] == "config_mismatch"


@pytest.mark.parametrize("holder", ["lease", "token"])
def test_kill_one_needs_its_lease_or_the_token_and_ends_the_process(manager: Manager, holder: str) -> None:
    info = manager.start(f"s-kill-{holder}")
    other = manager.start(f"s-kill-other-{holder}")
    url = f"/instances/{info['id']}"
    none = manager.client.delete(url)
    assert none.status_code == 403 and none.json()["error"] == "lease_required"
    assert LEASE in none.json()["detail"] and "Authorization: Bearer" in none.json()["detail"]
    wrong = manager.client.delete(url, headers=manager.lease(other["id"]))  # another instance's lease
    assert wrong.status_code == 403 and wrong.json()["error"] == "wrong_lease"
    assert manager.client.delete(url, headers={"Authorization": "Bearer bad"}).status_code == 401
    assert manager.client.get(url).json()["state"] == "RUNNING"
    r = manager.client.delete(url, headers=manager.lease(info["id"]) if holder == "lease" else AUTH)
    assert r.status_code == 200 and r.json()["state"] == "EXITED"
    assert info["pid"] not in manager.worker_pids()
    assert manager.client.get(url).status_code == 404
    assert any(e["kind"] == "exited" for e in manager.events(info["id"]))


def test_kill_all_ends_every_worker(manager: Manager) -> None:
    pids = {manager.start(f"s-all-{k}")["pid"] for k in range(3)}
    assert pids <= set(manager.worker_pids())
    r = manager.client.delete("/instances", headers=AUTH)
    assert r.status_code == 200 and len(r.json()["instances"]) == 3
    assert not pids & set(manager.worker_pids())
    assert manager.client.get("/instances").json()["instances"] == []


def test_restart_gives_a_fresh_process_and_the_old_generation_gets_409(manager: Manager) -> None:
    info = manager.start("s-restart")
    manager.call(info["id"], "echo")
    assert manager.client.post(f"/instances/{info['id']}/restart").status_code == 403
    assert manager.client.post(f"/instances/{info['id']}/restart", headers=AUTH).status_code == 200
    r = manager.client.post(f"/instances/{info['id']}/restart", headers=manager.lease(info["id"]))
    assert r.status_code == 200
    new = r.json()
    assert new["state"] == "RUNNING" and new["generation"] == 3 and new["restarts"] == 2
    assert new["pid"] != info["pid"] and not psutil.pid_exists(info["pid"])
    stale = manager.call(info["id"], "echo", generation=1)
    assert stale.status_code == 409 and stale.json()["generation"] == 3
    fresh = manager.call(info["id"], "echo", generation=3)
    assert fresh.status_code == 200 and fresh.json()["content"]["calls"] == 1  # a fresh world


def test_worker_exception_comes_back_with_traceback_and_worker_survives(manager: Manager) -> None:
    info = manager.start("s-boom")
    r = manager.call(info["id"], "boom")
    assert r.status_code == 502
    err = r.json()
    assert err["worker_error"]["type"] == "ZeroDivisionError"
    assert "boom on request" in err["worker_error"]["traceback"] and "Traceback" in err["worker_error"]["traceback"]
    r = manager.call(info["id"], "unserialisable")
    assert r.status_code == 502 and r.json()["worker_error"]["type"] == "TypeError"
    ok = manager.call(info["id"], "echo", {"value": 1})
    assert ok.status_code == 200 and ok.json()["content"]["pid"] == info["pid"]


@pytest.mark.parametrize(
    ("body", "status", "code"),
    [
        ({"session": "s-bad", "scene": "no_such_scene"}, 404, "unknown_scene"),
        ({"session": "../etc", "scene": "crashy"}, 422, "validation_error"),
        ({"session": "s-bad", "scene": "crashy", "config": {"nope": 1}}, 422, "invalid_config"),
        ({"session": "s-bad", "scene": "block_drop", "config": {"block_mass": -1}}, 422, "invalid_config"),
        ({"session": "s-bad", "scene": "crashy", "extra": 1}, 422, "validation_error"),
        ({"scene": "crashy"}, 422, "validation_error"),
    ],
)
def test_bad_create_bodies_get_4xx(manager: Manager, body: dict[str, object], status: int, code: str) -> None:
    r = manager.client.post("/instances", json=body)
    assert r.status_code == status, r.text
    assert r.json()["error"] == code and r.json()["detail"]


def test_bad_calls_get_4xx_and_break_nothing(manager: Manager) -> None:
    info = manager.start("s-badcall")
    iid = info["id"]

    def post(path: str, **kw: Any) -> Any:
        return manager.client.post(path, headers=manager.lease(iid), **kw)

    cases = [
        (post(f"/instances/{iid}/call", content=b"{not json"), 422, "malformed_json"),
        (post(f"/instances/{iid}/call", content=b"[1, 2]"), 422, "validation_error"),
        (post(f"/instances/{iid}/call", json={"args": {}}), 422, "validation_error"),
        (post(f"/instances/{iid}/call", json={"command": "echo", "surprise": 1}), 422, "validation_error"),
        (post(f"/instances/{iid}/call", json={"command": "nope"}), 404, "unknown_command"),
        (post(f"/instances/{iid}/call", json={"command": "hang", "args": {"seconds": "long"}}), 422, "invalid_args"),
        (post(f"/instances/{iid}/call", json={"command": "echo", "args": {"zzz": 1}}), 422, "invalid_args"),
        (post(f"/instances/{iid}/call", json={"command": "echo", "timeout_s": -1}), 422, "validation_error"),
        (post("/instances/unknown/call", json={"command": "echo"}), 404, "unknown_instance"),
        (post(f"/instances/{iid}/call", content=b"x" * (9 * 2**20)), 413, "payload_too_large"),
    ]
    for r, status, code in cases:
        assert r.status_code == status, (r.status_code, r.text)
        assert r.json()["error"] == code and r.json()["detail"]
    assert manager.client.get("/events", params={"since": -1}).status_code == 422
    assert manager.client.delete("/instances/nope", headers=AUTH).status_code == 404
    assert manager.client.post("/instances/nope/restart", headers=AUTH).status_code == 404
    assert manager.client.get("/instances/nope/images").status_code == 404
    bad_create = manager.client.post("/instances", content=b"{oops", headers={"content-type": "application/json"})
    assert bad_create.status_code == 422 and bad_create.json()["error"] == "validation_error"
    ok = manager.call(iid, "echo", {"value": "still here"})
    assert ok.status_code == 200 and ok.json()["content"]["pid"] == info["pid"]
    assert manager.client.get(f"/instances/{iid}").json()["restarts"] == 0


def test_block_drop_through_the_manager_and_images_zip(manager: Manager) -> None:
    info = manager.start("s-images", "block_drop", {"block_mass": 0.3})
    iid = info["id"]
    assert manager.call(iid, "reset", {"seed": 3}).status_code == 200
    r = manager.call(iid, "drop", {"pose": {"position": [0.0, 0.0, 0.1]}})
    assert r.status_code == 200 and r.json()["content"]["rested"]
    bad = manager.call(iid, "drop", {"pose": {"position": [0.0, 0.0, 0.02]}})  # inside the table
    assert bad.status_code == 422 and "overlaps" in bad.json()["detail"]
    for name in ("a", "b"):
        assert manager.call(iid, "screenshot", {"width": 64, "height": 48, "name": name}).status_code == 200
    assert manager.call(iid, "screenshot", {"name": "../../evil"}).status_code == 422
    z = manager.client.get(f"/instances/{iid}/images")
    assert z.status_code == 200 and z.headers["content-type"] == "application/zip"
    with zipfile.ZipFile(io.BytesIO(z.content)) as zf:
        assert sorted(zf.namelist()) == ["a.png", "b.png"]
        assert zf.read("a.png")[:8] == b"\x89PNG\r\n\x1a\n"
    assert manager.client.get(f"/instances/{iid}/images", params={"clear": True}).status_code == 403
    z = manager.client.get(f"/instances/{iid}/images", params={"clear": True}, headers=manager.lease(iid))
    assert len(zipfile.ZipFile(io.BytesIO(z.content)).namelist()) == 2
    z = manager.client.get(f"/instances/{iid}/images")
    assert zipfile.ZipFile(io.BytesIO(z.content)).namelist() == []


def test_events_since_filters_and_orders(manager: Manager) -> None:
    last = manager.client.get("/events").json()["last_seq"]
    info = manager.start("s-events")
    events = manager.client.get("/events", params={"since": last}).json()["events"]
    kinds = [e["kind"] for e in events if e["instance"] == info["id"]]
    assert kinds[:2] == ["starting", "running"]
    seqs = [e["seq"] for e in events]
    assert seqs == sorted(seqs) and all(s > last for s in seqs)


def test_call_fast_path_answers_like_fastapis_router(manager: Manager, fresh_manager: Any) -> None:
    """The manager answers the call route without FastAPI's router (``fast_call``); with it off, every reply --
    status, body, request id header, metrics label -- is the same."""
    plain: Manager = fresh_manager(fast_call="false")
    bodies: list[Any] = [
        {"command": "echo", "args": {"value": [1, "x"]}}, {"command": "nope"}, {"command": "echo", "args": {"z": 1}},
        {"command": "echo", "generation": 7}, {"command": "boom"}, b"{bad", b"[]", {"command": "echo", "timeout_s": 0},
        {"command": "echo", "timeout_s": 0.05}, {"command": "echo", "timeout_s": 0.5},
    ]
    answers = []
    for m in (manager, plain):
        iid = m.start("s-fast")["id"]
        got = []
        lease = {"x-request-id": "rid-1", **m.lease(iid)}
        credentials = [lease] * (len(bodies) + 1) + [{"x-request-id": "rid-1"}, {"x-request-id": "rid-1", LEASE: "x"},
                                                       {"x-request-id": "rid-1", "Authorization": "Bearer bad"}]
        for body, headers in zip([*bodies, None, *bodies[:3]], credentials, strict=True):
            path = f"/instances/{iid if body is not None else 'unknown'}/call"
            kw: dict[str, Any] = {"content": body} if isinstance(body, bytes) else {"json": body or {"command": "x"}}
            r = m.client.post(path, headers=headers, **kw)
            reply = r.json()
            reply.pop("id", None)
            if isinstance(reply.get("content"), dict):
                reply["content"].pop("pid")
            if "worker_error" in reply:
                reply["worker_error"] = reply["worker_error"]["type"]
            if "detail" in reply:
                reply["detail"] = reply["detail"].replace(iid, "<id>")
            got.append((r.status_code, r.headers["x-request-id"], reply))
        metrics = m.client.get("/metrics").text
        assert 'method="POST",route="/instances/{instance_id}/call",service="instance_manager",status="200"' \
            in metrics
        answers.append(got)
        m.client.delete("/instances", headers=AUTH)
    assert answers[0] == answers[1]
    assert [a[0] for a in answers[0]] == [200, 404, 422, 409, 502, 422, 422, 422, 422, 403, 404, 403, 403, 401]
    assert [a[2]["error"] for a in answers[0][8:10]] == ["timeout_too_short", "short_timeout_needs_token"]
    assert [a[2]["error"] for a in answers[0][11:13]] == ["lease_required", "wrong_lease"]
