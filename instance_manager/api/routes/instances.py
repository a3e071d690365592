"""Instances: start, list, kill, restart, forward calls, fetch a session's images."""

from __future__ import annotations

import io
import zipfile
from typing import Annotated, Any

import orjson
from fastapi import APIRouter, Query, Request, Response
from pydantic import ValidationError

from instance_manager.api.deps import SupervisorDep
from instance_manager.config import Settings
from instance_manager.models import CallReply, CallRequest, InstanceCreate, InstanceOut, InstancesOut
from instance_manager.supervisor import Supervisor
from services.app import OrjsonResponse
from services.auth import TokenDep
from services.errors import InvalidInput, NotFound
from services.openapi import error_responses

router = APIRouter(prefix="/instances", tags=["instances"], responses=error_responses(422))


def _documented(**descriptions: str) -> dict[int | str, dict[str, Any]]:
    """The kit's error body for each status named ``e<status>=description``."""
    out = error_responses(*(int(k[1:]) for k in descriptions))
    for key, text in descriptions.items():
        out[int(key[1:])]["description"] = text
    return out


_UNKNOWN = "unknown instance id"
_TOKEN = "missing or wrong bearer token"
_ERRORS = _documented(
    e404="unknown instance or command",
    e409="stale generation (body has the current one) or instance not running",
    e413="request body too large",
    e422="malformed body or args that the command's model refuses",
    e429="the instance's call queue is full",
    e502="the worker failed (its exception and traceback in worker_error)",
    e504="the call overran its timeout; the worker is replaced",
)


def _validation_text(exc: ValidationError) -> str:
    return "; ".join(
        f"{'.'.join(str(x) for x in e['loc']) or 'body'}: {e['msg']} (got {str(e.get('input'))[:80]})"
        for e in exc.errors()
    )


@router.post("", status_code=201, response_model=InstanceOut, summary="Start an instance for a session",
             responses={200: {"model": InstanceOut, "description": "the session's live instance (reused)"},
                        **_documented(e400="body not decodable as JSON text", e404="unknown scene",
                                      e409="the session's live instance has another config",
                                      e413="request body too large", e422="malformed body or invalid config",
                                      e503="capacity: max_instances or memory budget")})
async def create_instance(body: InstanceCreate, sup: SupervisorDep, response: Response) -> dict[str, Any]:
    inst, created = await sup.create(body.session, body.scene, body.config)
    response.status_code = 201 if created else 200
    return inst.describe()


@router.get("", response_model=InstancesOut, summary="All instances")
async def list_instances(sup: SupervisorDep) -> dict[str, Any]:
    return {"instances": [i.describe() for i in sup.all()]}


@router.get("/{instance_id}", response_model=InstanceOut, summary="One instance", responses=_documented(e404=_UNKNOWN))
async def get_instance(instance_id: str, sup: SupervisorDep) -> dict[str, Any]:
    return sup.get(instance_id).describe()


@router.delete("/{instance_id}", response_model=InstanceOut, summary="Kill one instance (Kill_<pid>)",
               responses=_documented(e401=_TOKEN, e404=_UNKNOWN))
async def delete_instance(instance_id: str, sup: SupervisorDep, _: TokenDep) -> dict[str, Any]:
    return (await sup.delete(instance_id)).describe()


@router.delete("", response_model=InstancesOut, summary="Kill every instance (Kill_all)",
               responses=_documented(e401=_TOKEN))
async def delete_all(sup: SupervisorDep, _: TokenDep) -> dict[str, Any]:
    return {"instances": [i.describe() for i in await sup.delete_all()]}


@router.post("/{instance_id}/restart", response_model=InstanceOut,
             summary="A fresh worker process, generation + 1 (Restart_<pid>)",
             responses=_documented(e401=_TOKEN, e404=_UNKNOWN))
async def restart_instance(instance_id: str, sup: SupervisorDep, _: TokenDep) -> dict[str, Any]:
    inst = sup.get(instance_id)
    await inst.restart("restart on request")
    return inst.describe()


@router.post(
    "/{instance_id}/call", response_model=CallReply, response_class=OrjsonResponse, responses=_ERRORS,
    summary="Forward a command to the instance's scene (one call at a time per instance)",
    openapi_extra={"requestBody": {"required": True, "content": {"application/json": {
        "schema": CallRequest.model_json_schema(ref_template="#/components/schemas/{model}")}}}},
)
async def call_instance(instance_id: str, request: Request) -> OrjsonResponse:
    # the hot route: no dependencies, the body parsed here (orjson + one model) rather than by FastAPI
    sup: Supervisor = request.app.state.supervisor
    settings: Settings = request.app.state.settings
    raw = await request.body()
    try:
        data = orjson.loads(raw)
    except orjson.JSONDecodeError as exc:
        raise InvalidInput(f"expected a JSON object {{command, args, generation, timeout_s}}, got malformed "
                           f"JSON ({exc})", code="malformed_json") from None
    try:
        req = CallRequest.model_validate(data)
    except ValidationError as exc:
        raise InvalidInput(_validation_text(exc), code="validation_error") from None
    inst = sup.get(instance_id)
    spec = inst.scene_cls.commands.get(req.command)
    if spec is None:
        raise NotFound(f"expected a command of scene {inst.scene_name!r} in {sorted(inst.scene_cls.commands)}, "
                       f"got {req.command!r}", code="unknown_command")
    try:
        # strict JSON-mode validation: what the args' JSON Schema says, no lax coercion (false is no seed)
        spec[1].model_validate_json(orjson.dumps(req.args), strict=True)
    except ValidationError as exc:
        raise InvalidInput(f"args of {req.command!r}: {_validation_text(exc)}", code="invalid_args") from None
    timeout = min(req.timeout_s or settings.call_timeout_s, settings.max_call_timeout_s)
    result, generation, fault = await inst.call(req.command, req.args, req.generation, timeout)
    body: dict[str, Any] = {"id": inst.id, "generation": generation, "content": result}
    if fault:
        body["fault"] = fault
    return OrjsonResponse(body)


@router.get("/{instance_id}/images", summary="Zip of the session's screenshots (Images)",
            response_class=Response,
            responses={200: {"content": {"application/zip": {"schema": {"type": "string", "format": "binary"}}},
                             "description": "a zip of the session's PNG screenshots (empty if none were taken)"},
                       **_documented(e404=_UNKNOWN, e422="bad query")})
async def get_images(
    instance_id: str, sup: SupervisorDep,
    clear: Annotated[bool, Query(description="delete the images once zipped, as the original did")] = False,
) -> Response:
    inst = sup.get(instance_id)
    files = sorted(inst.session_dir.glob("*.png")) if inst.session_dir.is_dir() else []
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for f in files:
            zf.write(f, arcname=f.name)
    if clear:
        for f in files:
            f.unlink(missing_ok=True)
    return Response(buf.getvalue(), media_type="application/zip",
                    headers={"Content-Disposition": f'attachment; filename="{inst.session}-images.zip"'})
