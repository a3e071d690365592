"""GET|POST /twincat: the original TwinCAT-HTTP-Server's request format, unchanged for its clients.

Differences from the original, on purpose: IEC 61131-3 integer widths (the original read SINT as 16,
INT as 32 and DINT as 64 bit); errors come with a real HTTP status and ``{"error", "detail"}`` (plus the
original's ``message`` field and the echoed request) instead of 200 and a message; ``types`` is optional
because the gateway knows them; writes need the bearer token unless
``DEEPBUILDER_GATEWAY_LEGACY_WRITES_WITHOUT_TOKEN`` is true; a write batch is validated whole first.
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request
from pydantic import ValidationError

from fieldbus_gateway.api.deps import GatewayDep, SettingsDep
from fieldbus_gateway.errors import TypeMismatch
from fieldbus_gateway.models import LegacyRequest
from fieldbus_gateway.types import IecType, parse_type
from services.app import OrjsonResponse
from services.auth import check_token
from services.errors import DeepbuilderError, InvalidInput
from services.openapi import error_responses

router = APIRouter(tags=["legacy"])


def _parse(body: bytes, request: Request) -> LegacyRequest:
    try:
        if body.strip():
            return LegacyRequest.model_validate_json(body)
        q = request.query_params
        data: dict[str, Any] = {"request_type": q.get("request_type"),
                                "names": [n for n in q.get("names", "").split(",") if n]}
        if q.get("types"):
            data["types"] = q["types"].split(",")
        if q.get("values") is not None:
            data["values"] = q["values"].split(",")
        return LegacyRequest.model_validate(data)
    except ValidationError as exc:
        parts = "; ".join(f"{'.'.join(str(p) for p in e['loc'])}: {e['msg']}" for e in exc.errors())
        raise InvalidInput("expected {request_type: read|write, names: [...], types?: [...], values?: [...]}, "
                           f"got: {parts}") from None


def _fail(exc: DeepbuilderError, req: LegacyRequest | None) -> OrjsonResponse:
    body: dict[str, Any] = {**exc.to_dict(), "message": exc.detail}
    if req is not None:
        body.update(req.model_dump(exclude_none=True))
    return OrjsonResponse(body, status_code=exc.status)


def _check_shapes(req: LegacyRequest, gateway: Any) -> None:
    if req.types is not None and len(req.types) != len(req.names):
        raise InvalidInput(f"expected {len(req.names)} types (one per name), got {len(req.types)}")
    if req.request_type == "write" and (req.values is None or len(req.values) != len(req.names)):
        got = "none" if req.values is None else len(req.values)
        raise InvalidInput(f"expected {len(req.names)} values (one per name) for a write, got {got}")
    for i, name in enumerate(req.names):
        var = gateway.variable(name)
        if req.types is None or not req.types[i] or var.type is None:
            continue
        claimed = parse_type(req.types[i])
        if not claimed.same_as(var.type):
            raise TypeMismatch(f"{name} is {var.type.name} on the PLC, the request says {req.types[i]!r} "
                               f"({claimed.name}); IEC widths: SINT 8, INT 16, DINT 32, LINT 64 bit")


_ERRORS = error_responses(400, 401, 403, 404, 409, 413, 422, 502, 503, 504)
_RESPONSES: dict[int | str, dict[str, Any]] = {200: {"model": LegacyRequest, "description": "The request echoed with "
                                                      "the types and the values read or written"}, **_ERRORS}
_QUERY = [{"name": n, "in": "query", "required": False, "schema": {"type": "string"}, "description": d} for n, d in (
    ("request_type", "read or write"), ("names", "comma-separated variable names"),
    ("types", "comma-separated IEC types (optional)"), ("values", "comma-separated values of a write"))]
_BODY = {"requestBody": {"required": False, "content": {"application/json": {
    "schema": {"$ref": "#/components/schemas/LegacyRequest"}}}}}
_SUMMARY = "Legacy TwinCAT-HTTP-Server format (request_type, names, types, values)"


@router.get("/twincat", response_class=OrjsonResponse, responses=_RESPONSES, summary=_SUMMARY,
            openapi_extra={"parameters": _QUERY}, description="The query form; a JSON body in the original "
                                                             "format is accepted too, as the original did.")
@router.post("/twincat", response_class=OrjsonResponse, responses=_RESPONSES, summary=_SUMMARY,
             openapi_extra=_BODY, description="A JSON body in the original format; an empty body falls back to "
                                              "the query parameters of the GET form.")
async def twincat(request: Request, gateway: GatewayDep, settings: SettingsDep) -> OrjsonResponse:
    req: LegacyRequest | None = None
    try:
        req = _parse(await request.body(), request)
        _check_shapes(req, gateway)
        types = req.types or [_type_name(gateway.variable(n).type) for n in req.names]
        if req.request_type == "read":
            items = await gateway.read_many(req.names)
            bad = next((i for i in items if i["status"] != 200), None)
            if bad is not None:
                return _fail(_as_error(bad), req)
            return OrjsonResponse({"request_type": "read", "names": req.names, "types": types,
                                   "values": [i["value"] for i in items]})
        if not settings.legacy_writes_without_token:
            auth = request.headers.get("authorization", "")
            scheme, _, token = auth.partition(" ")
            secret = settings.token.get_secret_value() if settings.token else None
            check_token(secret, token.strip() if scheme.lower() == "bearer" and token.strip() else None)
        assert req.values is not None
        checked, statuses = gateway.validate_batch(list(zip(req.names, req.values, strict=True)), lenient=True)
        bad = next((s for s in statuses if s["status"] != 200), None)
        if bad is None:
            results = await gateway.write_checked(checked)
            bad = next((s for s in results if s["status"] != 200), None)
        if bad is not None:
            return _fail(_as_error(bad), req)
        return OrjsonResponse({"request_type": "write", "names": req.names, "types": types,
                               "values": [value for _, value in checked]})
    except DeepbuilderError as exc:
        return _fail(exc, req)


def _type_name(t: IecType | None) -> str:
    return t.name if t is not None else ""


def _as_error(item: dict[str, Any]) -> DeepbuilderError:
    exc = DeepbuilderError(f"{item['name']}: {item['detail']}", code=item["error"])
    exc.status = item["status"]
    return exc
