"""Batch reads and writes with a status per item."""

from __future__ import annotations

from fastapi import APIRouter

from fieldbus_gateway.api.deps import GatewayDep, TokenDep
from fieldbus_gateway.models import BatchResponse, ReadRequest, WriteRequest
from services.app import OrjsonResponse
from services.openapi import error_responses

router = APIRouter(tags=["batch"])
#: what a write can answer besides 200 (per item, and for the batch as a whole)
WRITE_ERRORS = error_responses(400, 401, 403, 404, 409, 413, 422, 502, 503, 504)


@router.post("/read", response_class=OrjsonResponse,
             responses={200: {"model": BatchResponse}, **error_responses(400, 413, 422)},
             summary="Read many variables; 200 with a status per item")
async def read_batch(body: ReadRequest, gateway: GatewayDep) -> OrjsonResponse:
    return OrjsonResponse({"items": await gateway.read_many(body.names)})


@router.post("/write", response_class=OrjsonResponse, responses={200: {"model": BatchResponse}, **WRITE_ERRORS},
             summary="Write many variables (needs the token)",
             description="The batch is validated whole first: if any item is refused nothing is written and "
                         "the reply has the first refused item's status. Otherwise each driver's items are "
                         "written; the reply is 200 if all were, else the first failed item's status.")
async def write_batch(body: WriteRequest, gateway: GatewayDep, _: TokenDep) -> OrjsonResponse:
    checked, statuses = gateway.validate_batch([(i.name, i.value) for i in body.items])
    bad = next((s for s in statuses if s["status"] != 200), None)
    if bad is not None:
        return OrjsonResponse({"error": bad["error"], "detail": f"nothing was written: {bad['name']}: {bad['detail']}",
                               "items": statuses}, status_code=bad["status"])
    results = await gateway.write_checked(checked)
    bad = next((s for s in results if s["status"] != 200), None)
    if bad is not None:
        return OrjsonResponse({"error": bad["error"], "detail": f"{bad['name']}: {bad['detail']}", "items": results},
                              status_code=bad["status"])
    return OrjsonResponse({"items": results})
