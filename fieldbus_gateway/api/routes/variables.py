"""The symbol table and single-variable reads and writes."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Path

from fieldbus_gateway.api.deps import GatewayDep, TokenDep
from fieldbus_gateway.models import Reading, VariableList, WriteValue
from services.app import OrjsonResponse
from services.openapi import error_responses

router = APIRouter(tags=["variables"])
READ_ERRORS = error_responses(404, 422, 502, 503, 504)
WRITE_ERRORS = error_responses(400, 401, 403, 404, 409, 413, 422, 502, 503, 504)
ReadName = Annotated[str, Path(min_length=1, max_length=200, examples=["GVL.FieldTC1"])]
WriteName = Annotated[str, Path(min_length=1, max_length=200, examples=["GVL.fMiniNozzleSP"])]


@router.get("/variables", response_model=VariableList, summary="The symbol table")
async def list_variables(gateway: GatewayDep) -> OrjsonResponse:
    rows: list[dict[str, Any]] = [
        {"name": v.name, "type": v.type.name if v.type else None, "access": v.access, "min": v.min, "max": v.max,
         "unit": v.unit, "description": v.description, "driver": v.driver}
        for v in gateway.variables.values()
    ]
    return OrjsonResponse({"variables": rows})


@router.get("/variables/{name}", response_class=OrjsonResponse, responses={200: {"model": Reading}, **READ_ERRORS},
            summary="Read one variable")
async def read_variable(name: ReadName, gateway: GatewayDep) -> OrjsonResponse:
    return OrjsonResponse(await gateway.read_one(name))


@router.put("/variables/{name}", response_class=OrjsonResponse, responses={200: {"model": Reading}, **WRITE_ERRORS},
            summary="Write one variable (needs the token)")
async def write_variable(name: WriteName, body: WriteValue, gateway: GatewayDep, _: TokenDep) -> OrjsonResponse:
    return OrjsonResponse(await gateway.write_one(name, body.value))
