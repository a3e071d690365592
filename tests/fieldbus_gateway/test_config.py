from __future__ import annotations

from pathlib import Path

import pytest

from fieldbus_gateway.config import DEFAULT_CONFIG, Settings, load_config
from fieldbus_gateway.errors import ConfigError
from fieldbus_gateway.gateway import Gateway
from tests.fieldbus_gateway.conftest import write_config


def test_default_config_and_settings(monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = load_config(DEFAULT_CONFIG)
    assert cfg.drivers["extruder"].kind == "sim"
    sp = next(v for v in cfg.variables if v.name == "GVL.fMiniNozzleSP")
    assert sp.max == 260 and sp.access == "rw" and sp.driver == "extruder"
    monkeypatch.setenv("DEEPBUILDER_GATEWAY_PORT", "9123")
    monkeypatch.setenv("DEEPBUILDER_GATEWAY_TIME_SCALE", "8")
    s = Settings()
    assert s.port == 9123 and s.time_scale == 8 and s.host == "127.0.0.1" and not s.legacy_writes_without_token
    assert Settings(port=1).port == 1


@pytest.mark.parametrize(("drivers", "variables", "needle"), [
    ({}, [], "at least one driver"),
    ({"a": {"kind": "sim"}}, [{"name": "x"}, {"name": "x"}], "declared twice"),
    ({"a": {"kind": "sim"}, "b": {"kind": "sim"}}, [{"name": "x"}], "expected 'driver'"),
    ({"a": {"kind": "sim"}}, [{"name": "x", "driver": "z"}], "expected driver in"),
    ({"a": {"kind": "can"}}, [], "kind"),
    ({"a": {"kind": "sim"}}, [{"name": "x", "min": 5, "max": 1}], "min <= max"),
    ({"a": {"kind": "sim"}}, [{"name": "x", "acces": "rw"}], "acces"),
])
def test_bad_configs_say_what_is_wrong(tmp_path: Path, drivers: dict, variables: list, needle: str) -> None:
    with pytest.raises(ConfigError, match=needle):
        load_config(write_config(tmp_path, drivers, variables))


def test_unreadable_config(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("drivers: [")
    with pytest.raises(ConfigError):
        load_config(bad)


async def test_modbus_needs_types_and_addresses(tmp_path: Path) -> None:
    path = write_config(tmp_path, {"io": {"kind": "modbus", "port": 1}}, [{"name": "x", "address": "holding:1"}])
    with pytest.raises(ConfigError, match="cannot report types"):
        await Gateway(load_config(path), Settings()).start()
    path = write_config(tmp_path, {"io": {"kind": "modbus", "port": 1}}, [{"name": "x", "type": "INT",
                                                                           "address": "register:1"}])
    with pytest.raises(ConfigError, match=r"coil\|discrete\|holding\|input"):
        await Gateway(load_config(path), Settings()).start()
