"""Request and response schemas of the gateway's HTTP API."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

Name = Field(min_length=1, max_length=200)


class VariableInfo(BaseModel):
    name: str
    type: str | None = Field(description="IEC 61131-3 type; null while the PLC has not reported it yet")
    access: Literal["r", "rw"]
    min: float | None = None
    max: float | None = None
    unit: str = ""
    description: str = ""
    driver: str


class VariableList(BaseModel):
    variables: list[VariableInfo]


class Reading(BaseModel):
    name: str
    value: Any
    type: str | None
    timestamp: str = Field(description="ISO 8601, UTC, when the gateway got the value")
    quality: Literal["good", "bad"] = "good"


class WriteValue(BaseModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [{"value": 210.0}]})
    value: Any = Field(description="JSON value of the variable's IEC type (TIME in ms, DATE as YYYY-MM-DD)")


class ReadRequest(BaseModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [
        {"names": ["GVL.FieldTC1", "GVL.fMiniNozzleSP", "GVL.sState"]}]})
    names: list[str] = Field(min_length=1, max_length=1000)


class WriteItem(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str = Name
    value: Any


class WriteRequest(BaseModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [
        {"items": [{"name": "GVL.ENABLE", "value": True}, {"name": "GVL.fMiniNozzleSP", "value": 210.0}]}]})
    items: list[WriteItem] = Field(min_length=1, max_length=1000)


class ItemStatus(BaseModel):
    name: str
    status: int = Field(description="HTTP status of this item: 200, 403, 404, 422, 409, 502 or 503")
    value: Any = None
    type: str | None = None
    timestamp: str | None = None
    quality: str | None = None
    error: str | None = None
    detail: str | None = None


class BatchResponse(BaseModel):
    items: list[ItemStatus]


class LegacyRequest(BaseModel):
    """The original TwinCAT-HTTP-Server's request (and reply) format."""

    model_config = ConfigDict(extra="ignore", json_schema_extra={"examples": [
        {"request_type": "read", "names": ["GVL.FieldTC1", "GVL.fMiniNozzleSP"], "types": ["INT", "LREAL"]},
        {"request_type": "write", "names": ["GVL.bFanOn"], "types": ["BOOL"], "values": [True]}]})
    request_type: Literal["read", "write"]
    names: list[str] = Field(min_length=1, max_length=1000)
    types: list[str] | None = Field(None, description="optional: the gateway knows the types")
    values: list[Any] | None = None


class TrafficEntry(BaseModel):
    seq: int
    time: float
    channel: Literal["http", "plc"]
    dir: Literal[">", "<"]
    request_id: str
    driver: str | None
    status: int | None
    text: str


class TrafficResponse(BaseModel):
    entries: list[TrafficEntry]
    last: int
    unlogged_polls: int
