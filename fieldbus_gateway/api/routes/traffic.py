"""GET /traffic: recent requests and the PLC traffic they caused."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query

from fieldbus_gateway.api.deps import GatewayDep
from fieldbus_gateway.models import TrafficResponse
from services.app import OrjsonResponse
from services.openapi import error_responses

router = APIRouter(tags=["monitor"])


@router.get("/traffic", response_class=OrjsonResponse,
            responses={200: {"model": TrafficResponse}, **error_responses(422)},
            summary="Recent HTTP requests and PLC traffic (page with since=<last seq>)")
async def traffic(gateway: GatewayDep, since: Annotated[int, Query(ge=0, le=2**63 - 1)] = 0,
                  limit: Annotated[int, Query(ge=1, le=1000)] = 200) -> OrjsonResponse:
    entries = gateway.traffic.since(since, limit)
    last = entries[-1]["seq"] if entries else since
    return OrjsonResponse({"entries": entries, "last": last, "unlogged_polls": gateway.traffic.unlogged_polls})
