"""Test-only scenes that misbehave on command: crash, hang, leak memory, raise, report a fault.

Loaded by the manager through ``DEEPBUILDER_MANAGER_EXTRA_SCENES``; never part of the product.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from simulation.worker.scenes.base import NoArgs, Scene, SceneConfig, command

TEST_SCENES = {
    "crashy": "tests.instance_manager.scenes:CrashyScene",
    "broken_start": "tests.instance_manager.scenes:BrokenStartScene",
}


class CrashyConfig(SceneConfig):
    label: str = "x"
    start_delay_s: float = Field(default=0.0, ge=0, le=30)


class Seconds(BaseModel):
    model_config = ConfigDict(extra="forbid")
    seconds: float = Field(ge=0, le=600)


class Megabytes(BaseModel):
    model_config = ConfigDict(extra="forbid")
    mb: int = Field(ge=1, le=4096)


class Echo(BaseModel):
    model_config = ConfigDict(extra="forbid")
    value: Any = None
    count: int = Field(default=0, ge=0, le=1000)


class CrashyScene(Scene):
    name = "crashy"
    description = "test scene: crashes, hangs, leaks or breaks on command"
    Config = CrashyConfig

    def __init__(self, config: SceneConfig, session_dir: Path) -> None:
        super().__init__(config, session_dir)
        assert isinstance(config, CrashyConfig)
        time.sleep(config.start_delay_s)
        self.hoard: list[bytearray] = []
        self.faulty: str | None = None
        self.calls = 0

    @command(Echo)
    def echo(self, args: Echo) -> dict[str, Any]:
        """Return the value, the pid and how many calls this process has served."""
        self.calls += 1
        return {"value": args.value, "pid": os.getpid(), "calls": self.calls}

    @command(NoArgs)
    def crash(self, args: NoArgs) -> None:
        """End the process at once, as a segfault in C would."""
        os._exit(3)

    @command(Seconds)
    def hang(self, args: Seconds) -> dict[str, float]:
        """Sleep (the heartbeat thread goes on: only the call timeout catches this); say when (unix time)."""
        started = time.time()
        time.sleep(args.seconds)
        return {"slept": args.seconds, "started": started, "ended": time.time()}

    @command(Seconds)
    def spin(self, args: Seconds) -> dict[str, int]:
        """Burn CPU in Python for ``seconds`` (for throughput measurements)."""
        end = time.perf_counter() + args.seconds
        n = 0
        while time.perf_counter() < end:
            n += 1
        return {"loops": n}

    @command(Megabytes)
    def balloon(self, args: Megabytes) -> dict[str, int]:
        """Allocate and touch ``mb`` megabytes and keep them."""
        block = bytearray(args.mb * 2**20)
        for i in range(0, len(block), 4096):
            block[i] = 1
        self.hoard.append(block)
        return {"held_mb": sum(len(b) for b in self.hoard) // 2**20}

    @command(NoArgs)
    def boom(self, args: NoArgs) -> None:
        """Raise inside the command (the worker survives it)."""
        raise ZeroDivisionError("boom on request")

    @command(NoArgs)
    def unserialisable(self, args: NoArgs) -> Any:
        """Return something orjson cannot encode."""
        return {"x": object()}

    @command(NoArgs)
    def break_physics(self, args: NoArgs) -> dict[str, bool]:
        """From now on ``check_health`` reports a faulty simulation."""
        self.faulty = "a body has a NaN position (test)"
        return {"broken": True}

    def check_health(self) -> str | None:
        return self.faulty


class BrokenStartScene(Scene):
    name = "broken_start"
    description = "test scene: the worker dies while building the scene"

    def __init__(self, config: SceneConfig, session_dir: Path) -> None:
        os._exit(7)
