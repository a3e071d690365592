"""Settings of the gateway and the config file that chooses the drivers and declares the variables."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from fieldbus_gateway.errors import ConfigError
from services.config import ServiceSettings

DEFAULT_CONFIG = Path(__file__).parent / "configs" / "sim_extruder.yaml"


class Settings(ServiceSettings):
    """``DEEPBUILDER_GATEWAY_*`` variables only (never bare names: honcho sets ``PORT`` for every process);
    the token is the kit's ``DEEPBUILDER_TOKEN``."""

    port: int = Field(default=8528, validation_alias="DEEPBUILDER_GATEWAY_PORT")
    #: The YAML file that chooses the drivers and declares the variables.
    config_path: Path = Field(default=DEFAULT_CONFIG, validation_alias="DEEPBUILDER_GATEWAY_CONFIG")
    #: Overrides every ``sim`` driver's time scale (tests run the physics faster than real time).
    time_scale: float | None = Field(default=None, gt=0, validation_alias="DEEPBUILDER_GATEWAY_TIME_SCALE")
    #: The legacy ``/twincat`` route writes without a token only when this is explicitly true.
    legacy_writes_without_token: bool = Field(
        default=False, validation_alias="DEEPBUILDER_GATEWAY_LEGACY_WRITES_WITHOUT_TOKEN")
    #: Entries kept in the traffic log (GET /traffic).
    traffic_size: int = Field(default=1000, ge=10, validation_alias="DEEPBUILDER_GATEWAY_TRAFFIC_SIZE")


class _Driver(BaseModel):
    model_config = ConfigDict(extra="forbid")
    #: Seconds per operation before the PLC counts as unreachable.
    timeout_s: float = Field(0.5, gt=0)
    #: Poll period for subscriptions (WS /subscribe).
    poll_interval_s: float = Field(0.01, gt=0)
    #: Health probe period while idle, and the reconnect back-off bounds.
    probe_interval_s: float = Field(1.0, gt=0)
    backoff_min_s: float = Field(0.1, gt=0)
    backoff_max_s: float = Field(2.0, gt=0)


class SimDriverConfig(_Driver):
    kind: Literal["sim"]
    time_scale: float = Field(1.0, gt=0)
    ambient_c: float = 25.0
    #: The nozzle set point the simulated PLC itself accepts at most (the variable's ``max`` is the gateway's).
    nozzle_max_c: float = 300.0
    poll_interval_s: float = Field(0.005, gt=0)


class AdsDriverConfig(_Driver):
    kind: Literal["ads"]
    ams_net_id: str = "127.0.0.1.1.1"
    ams_port: int = 851
    ip_address: str = "127.0.0.1"


class ModbusDriverConfig(_Driver):
    kind: Literal["modbus"]
    host: str = "127.0.0.1"
    port: int = 502
    device_id: int = 1
    #: Order of the 16-bit registers of a 32/64-bit value: "big" (ABCD, most significant first) or "little".
    word_order: Literal["big", "little"] = "big"


class OpcuaDriverConfig(_Driver):
    kind: Literal["opcua"]
    endpoint: str = "opc.tcp://127.0.0.1:4840/"


DriverConfig = Annotated[SimDriverConfig | AdsDriverConfig | ModbusDriverConfig | OpcuaDriverConfig,
                         Field(discriminator="kind")]


class VariableConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str = Field(min_length=1, max_length=200)
    #: Driver name; may be left out when the file has one driver.
    driver: str | None = None
    #: IEC 61131-3 type; may be left out where the driver looks it up from the PLC (ads, opcua, sim).
    type: str | None = None
    access: Literal["r", "rw"] = "r"
    min: float | None = None
    max: float | None = None
    unit: str = ""
    description: str = ""
    #: Driver-specific address: ADS symbol (default: name), Modbus "holding:10" / "input:3" / "coil:0" /
    #: "discrete:2", OPC UA node id "ns=2;s=Extruder.Temp". The sim driver ignores it.
    address: str | None = None

    @model_validator(mode="after")
    def _limits(self) -> VariableConfig:
        if self.min is not None and self.max is not None and self.min > self.max:
            raise ValueError(f"{self.name}: expected min <= max, got min={self.min} max={self.max}")
        return self


class GatewayConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")
    drivers: dict[str, DriverConfig]
    variables: list[VariableConfig] = Field(default_factory=list)

    @model_validator(mode="after")
    def _check(self) -> GatewayConfig:
        if not self.drivers:
            raise ValueError("expected at least one driver")
        seen: set[str] = set()
        only = next(iter(self.drivers)) if len(self.drivers) == 1 else None
        for var in self.variables:
            if var.name in seen:
                raise ValueError(f"variable {var.name!r} is declared twice")
            seen.add(var.name)
            if var.driver is None:
                if only is None:
                    raise ValueError(f"{var.name}: expected 'driver' (one of {sorted(self.drivers)}), got none")
                var.driver = only
            elif var.driver not in self.drivers:
                raise ValueError(f"{var.name}: expected driver in {sorted(self.drivers)}, got {var.driver!r}")
        return self


def load_config(path: Path) -> GatewayConfig:
    """Read and validate the YAML config file (``ConfigError`` says what was expected)."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"cannot read gateway config {path}: {exc}") from exc
    try:
        return GatewayConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(f"invalid gateway config {path}: {exc}") from exc
