"""The worker runtime in a real ``python -m simulation.worker`` process."""

from __future__ import annotations

import asyncio
import os
import signal
import time
from collections.abc import AsyncIterator
from pathlib import Path

import psutil
import pytest

from services.process import spawn_worker
from services.protocol import AsyncWorkerConnection, WorkerError, WorkerGone

ROOT = Path(__file__).resolve().parents[2]
CRASHY = "tests.instance_manager.scenes:CrashyScene"


@pytest.fixture
async def worker(tmp_path: Path) -> AsyncIterator[tuple[AsyncWorkerConnection, int, list[dict[str, object]]]]:
    os.chdir(ROOT)
    spawned = spawn_worker(tmp_path / "run", "w1", log_path=tmp_path / "w.log")
    beats: list[dict[str, object]] = []
    conn = await AsyncWorkerConnection.open(spawned.sock, beats.append)
    try:
        yield conn, spawned.proc.pid, beats
    finally:
        await conn.close()
        spawned.sock.close()
        if spawned.proc.poll() is None:
            spawned.proc.kill()
        spawned.proc.wait(5)


async def _init(conn: AsyncWorkerConnection, tmp_path: Path, scene: str = CRASHY) -> object:
    result, _ = await conn.call("_init", {"scene": scene, "config": {}, "session_dir": str(tmp_path / "s"),
                                          "heartbeat_interval_s": 0.05}, 20)
    return result


async def test_commands_before_init_are_refused_then_served(worker: tuple, tmp_path: Path) -> None:
    conn, pid, _ = worker
    with pytest.raises(WorkerError, match="_init"):
        await conn.call("echo", {}, 5)
    assert (await _init(conn, tmp_path))["pid"] == pid  # type: ignore[index]
    assert await conn.call("echo", {"value": 3}, 5) == ({"value": 3, "pid": pid, "calls": 1}, None)
    assert (await conn.call("_ping", {}, 5))[0]["pong"] is True


async def test_errors_carry_type_and_traceback_and_worker_goes_on(worker: tuple, tmp_path: Path) -> None:
    conn, pid, _ = worker
    await _init(conn, tmp_path)
    with pytest.raises(WorkerError) as info:
        await conn.call("boom", {}, 5)
    assert info.value.type == "ZeroDivisionError" and "scenes.py" in info.value.traceback
    reply = await conn.request("nope", {}, 5)
    assert reply["ok"] is False and reply["error"]["code"] == "unknown_command"
    reply = await conn.request("echo", {"count": -1}, 5)
    assert reply["error"]["status"] == 422 and reply["error"]["type"] == "ValidationError"
    reply = await conn.request("echo", [1], 5)  # args not an object
    assert reply["error"]["code"] == "bad_args"
    assert (await conn.call("echo", {}, 5))[0]["pid"] == pid


async def test_heartbeats_flow_during_a_long_call_and_stop_on_sigstop(worker: tuple, tmp_path: Path) -> None:
    conn, pid, beats = worker
    await _init(conn, tmp_path)
    before = len(beats)
    await conn.call("hang", {"seconds": 0.5}, 5)
    during = [b for b in beats[before:] if b["busy"]]
    assert len(during) >= 3 and all(int(str(b["rss"])) > 10 * 2**20 for b in during)
    os.kill(pid, signal.SIGSTOP)
    try:
        deadline = time.monotonic() + 10
        while psutil.Process(pid).status() != psutil.STATUS_STOPPED:
            assert time.monotonic() < deadline, "the worker did not stop"
            await asyncio.sleep(0.01)
        await asyncio.sleep(0.1)  # frames sent before the stop are read
        n = len(beats)
        await asyncio.sleep(0.4)
        assert len(beats) == n
    finally:
        os.kill(pid, signal.SIGCONT)


async def test_health_reason_rides_on_the_reply(worker: tuple, tmp_path: Path) -> None:
    conn, _, _ = worker
    await _init(conn, tmp_path)
    assert (await conn.call("echo", {}, 5))[1] is None
    await conn.call("break_physics", {}, 5)
    assert "NaN" in str((await conn.call("echo", {}, 5))[1])


async def test_worker_exits_on_end_of_file(worker: tuple, tmp_path: Path) -> None:
    conn, pid, _ = worker
    await _init(conn, tmp_path)
    conn.writer.close()
    deadline = time.monotonic() + 5
    while psutil.pid_exists(pid) and psutil.Process(pid).status() != psutil.STATUS_ZOMBIE:
        assert time.monotonic() < deadline, "worker did not exit on EOF"
        await asyncio.sleep(0.02)


async def test_crash_mid_call_surfaces_as_worker_gone(worker: tuple, tmp_path: Path) -> None:
    conn, _, _ = worker
    await _init(conn, tmp_path)
    with pytest.raises(WorkerGone):
        await conn.call("crash", {}, 5)


async def test_block_drop_scene_in_a_worker(worker: tuple, tmp_path: Path) -> None:
    conn, _, _ = worker
    result = await _init(conn, tmp_path, "simulation.worker.scenes.block_drop:BlockDropScene")
    assert result["scene"] == "block_drop"  # type: ignore[index]
    out, health = await conn.call("drop", {"pose": {"position": [0.1, 0.1, 0.2]}}, 10)
    assert out["rested"] and health is None
    shot, _ = await conn.call("screenshot", {"width": 32, "height": 32}, 10)
    assert (tmp_path / "s" / shot["file"]).stat().st_size > 0


async def test_the_printing_scenes_after_reply_runs_once_its_reply_is_sent(worker: tuple, tmp_path: Path) -> None:
    """The worker calls the scene's ``after_reply`` after each reply: a printed act's mesh is in the cell before the
    next act, which then spends nothing on it (issue 34)."""
    from simulation.sim.printing_cell import action_at
    from simulation.worker.scenes.printing_spec import PrintingConfig

    conn, _, _ = worker
    await _init(conn, tmp_path, "simulation.worker.scenes.printing:PrintingScene")
    start, _ = await conn.call("reset", {"seed": 3}, 30)
    x, y, _ = start["blocks"][0]["position"]
    top, printed = start["blocks"][0]["size"][2], 0
    cfg = PrintingConfig()
    for _ in range(3):
        info, _ = await conn.call("act", {"action": action_at(cfg, x, y, top + cfg.segment_size[2] / 2 - 0.01)}, 30)
        assert info["time_s"]["state_mesh"] == pytest.approx(0.0, abs=1e-4)  # taken while the reply travelled
        printed += info["printable"]
        top = info["height_after"]
    assert printed >= 2
