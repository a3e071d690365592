"""The watchdog: crashes, hangs, SIGSTOP, memory balloons, faulty simulations, crash loops,
queue and capacity limits -- each with real worker processes."""

from __future__ import annotations

import os
import signal
import threading
import time
from typing import Any

import httpx
import psutil

from tests.instance_manager.conftest import AUTH, Manager


def _kinds(m: Manager, iid: str) -> list[str]:
    return [e["kind"] for e in m.events(iid)]


def test_kill_9_comes_back_running_with_next_generation_and_stale_409(fresh_manager: Any) -> None:
    m: Manager = fresh_manager()
    info = m.start("s-k9")
    m.wait_for(info["id"], lambda i: i["uptime_s"] > 0.6)  # past min_uptime: a crash after a good run is no
    # failed start
    os.kill(info["pid"], signal.SIGKILL)
    new = m.wait_for(info["id"], lambda i: i["state"] == "RUNNING" and i["generation"] == 2)
    assert new["pid"] != info["pid"] and new["restarts"] == 1
    stale = m.call(info["id"], "echo", generation=1)
    assert stale.status_code == 409
    assert stale.json()["error"] == "stale_generation" and stale.json()["generation"] == 2
    assert m.call(info["id"], "echo", generation=2).status_code == 200
    events = m.events(info["id"])
    crashed = [e for e in events if e["kind"] == "crashed"]
    assert crashed and "signal 9" in crashed[0]["reason"]


def test_crash_during_a_call_is_502_then_replaced(fresh_manager: Any) -> None:
    m: Manager = fresh_manager()
    info = m.start("s-crashcall")
    m.wait_for(info["id"], lambda i: i["uptime_s"] > 0.6)
    r = m.call(info["id"], "crash")
    assert r.status_code == 502 and r.json()["error"] == "worker_failed"
    m.wait_for(info["id"], lambda i: i["state"] == "RUNNING" and i["generation"] == 2)


def test_sigstop_is_detected_by_missing_heartbeats_and_replaced(fresh_manager: Any) -> None:
    m: Manager = fresh_manager()
    info = m.start("s-stop")
    os.kill(info["pid"], signal.SIGSTOP)
    new = m.wait_for(info["id"], lambda i: i["state"] == "RUNNING" and i["generation"] == 2, timeout=10)
    assert new["pid"] != info["pid"]
    assert not psutil.pid_exists(info["pid"]) or psutil.Process(info["pid"]).status() == psutil.STATUS_ZOMBIE
    reasons = [e["reason"] for e in m.events(info["id"]) if e["kind"] == "unresponsive"]
    assert reasons and "no heartbeat" in reasons[0]


def test_hung_call_times_out_with_504_and_worker_is_replaced(fresh_manager: Any) -> None:
    m: Manager = fresh_manager()
    info = m.start("s-hang")
    t0 = time.monotonic()
    r = m.call(info["id"], "hang", {"seconds": 30}, timeout_s=0.5, headers=AUTH)  # below the default: admin only
    assert r.status_code == 504 and r.json()["error"] == "call_timeout"
    assert time.monotonic() - t0 < 20  # well before the 30 s the command would sleep
    m.wait_for(info["id"], lambda i: i["state"] == "RUNNING" and i["generation"] == 2)
    assert "timeout" in _kinds(m, info["id"])


def test_memory_balloon_over_the_limit_is_killed_and_replaced(fresh_manager: Any) -> None:
    m: Manager = fresh_manager(worker_rss_limit_mb=200)
    info = m.start("s-balloon")
    r = m.call(info["id"], "balloon", {"mb": 300})
    assert r.status_code in (200, 502)  # 502 when the watchdog kills it while it is still filling memory
    new = m.wait_for(info["id"], lambda i: i["state"] == "RUNNING" and i["generation"] == 2)
    assert new["pid"] != info["pid"]
    reasons = [e["reason"] for e in m.events(info["id"]) if e["kind"] == "memory"]
    assert reasons and "over the limit 200 MB" in reasons[0], m.events(info["id"])


def test_faulty_simulation_is_reported_and_reset_with_new_generation(fresh_manager: Any) -> None:
    m: Manager = fresh_manager()
    info = m.start("s-fault")
    r = m.call(info["id"], "break_physics", generation=1)
    assert r.status_code == 200 and "NaN" in r.json()["fault"]
    m.wait_for(info["id"], lambda i: i["state"] == "RUNNING" and i["generation"] == 2)
    assert m.call(info["id"], "echo", generation=1).status_code == 409
    assert "faulty" in _kinds(m, info["id"])


def test_crash_loop_goes_fatal_after_max_failures(fresh_manager: Any) -> None:
    m: Manager = fresh_manager(max_failures=3)
    r = m.client.post("/instances", json={"session": "s-loop", "scene": "broken_start"})
    assert r.status_code == 201
    info = m.wait_for(m.remember(r)["id"], lambda i: i["state"] == "FATAL")
    assert info["failures"] == 3 and info["generation"] == 3 and info["pid"] is None
    kinds = _kinds(m, info["id"])
    assert kinds.count("starting") == 3 and kinds.count("backoff") == 2 and kinds[-1] == "fatal"
    call = m.call(info["id"], "ping")
    assert call.status_code == 409 and call.json()["error"] == "instance_not_running"
    assert m.client.get("/healthz").json()["fatal"] == 1


def test_one_call_at_a_time_per_instance_and_full_queue_is_429(fresh_manager: Any) -> None:
    m: Manager = fresh_manager(queue_limit=2)
    a = m.start("s-queue-a")
    b = m.start("s-queue-b")
    results: dict[str, list[httpx.Response]] = {a["id"]: [], b["id"]: []}

    def slow(iid: str) -> None:
        with httpx.Client(base_url=m.url, timeout=30, headers=m.lease(iid)) as c:
            results[iid].append(c.post(f"/instances/{iid}/call", json={"command": "hang", "args": {"seconds": 0.6}}))

    threads = [threading.Thread(target=slow, args=(a["id"],)) for _ in range(2)]
    threads.append(threading.Thread(target=slow, args=(b["id"],)))
    for t in threads:
        t.start()
    # both of a's calls are in (one running, one waiting) before the third arrives
    m.wait_for(a["id"], lambda i: i["queued_calls"] == 2, timeout=5)
    full = m.call(a["id"], "echo")
    assert full.status_code == 429 and full.json()["error"] == "queue_full"
    for t in threads:
        t.join()
    assert all(r.status_code == 200 for rs in results.values() for r in rs), results
    # the workers' own clocks: a's two calls ran one after the other, b's beside one of them
    (a1, a2) = sorted((r.json()["content"]["started"], r.json()["content"]["ended"]) for r in results[a["id"]])
    ((b1, b2),) = [(r.json()["content"]["started"], r.json()["content"]["ended"]) for r in results[b["id"]]]
    assert a1[1] <= a2[0]
    assert any(b1 < end and b2 > start for start, end in (a1, a2))


def test_capacity_limits_answer_503_saying_which_sessions_hold_the_slots(fresh_manager: Any) -> None:
    m: Manager = fresh_manager(max_instances=2)
    held = [m.start("s-cap-1"), m.start("s-cap-2")]
    time.sleep(0.3)
    r = m.client.post("/instances", json={"session": "s-cap-3", "scene": "crashy"})
    assert r.status_code == 503 and "max_instances" in r.json()["detail"]
    body = r.json()
    assert [(h["session"], h["instance"], h["state"]) for h in body["holders"]] == \
        [(i["session"], i["id"], "RUNNING") for i in held]
    assert all(h["idle_s"] >= 0.3 and h["created"] == i["created"] for h, i in zip(body["holders"], held, strict=True))
    for words in ("'s-cap-1'", "'s-cap-2'", held[0]["id"], "idle", "DELETE /instances/{id}", "X-Deepbuilder-Lease",
                  "DELETE /instances with the admin token", "idle_timeout_s = 1800"):
        assert words in body["detail"], (words, body["detail"])
    assert len(body["free"]) == 3 and not any(i["lease"] in r.text for i in held)
    # freed with its lease, the slot takes the new session
    assert m.client.delete(f"/instances/{held[0]['id']}", headers=m.lease(held[0]["id"])).status_code == 200
    assert m.client.post("/instances", json={"session": "s-cap-3", "scene": "crashy"}).status_code == 201
    m.client.delete("/instances", headers=AUTH)
    m2: Manager = fresh_manager(memory_budget_mb=110, worker_rss_estimate_mb=100)
    first = m2.start("s-mem-1")
    m2.wait_for(first["id"], lambda i: i["rss_bytes"] > 0)
    r = m2.client.post("/instances", json={"session": "s-mem-2", "scene": "crashy"})
    assert r.status_code == 503 and "memory budget" in r.json()["detail"]
