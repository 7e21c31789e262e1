"""The simulated plant served over OPC UA beside the service, if any."""

from typing import Any

from fastapi import APIRouter, Request

from idopt.api.deps import Viewer
from idopt.api.http_errors import RESPONSES
from idopt.api.services.plant_server import describe
from idopt.errors import NotFound

router = APIRouter(prefix="/api/plant-server", tags=["plant server"])


@router.get(
    "",
    responses=RESPONSES,
    summary="The simulated plant server beside this service, and the 'plant' field of a run against it",
)
def plant_server(request: Request, _: Viewer) -> dict[str, Any]:
    thread = request.app.state.plant_server
    if thread is None:
        raise NotFound("no simulated plant is served beside this service (idopt serve --plant-server SCENARIO)")
    return describe(thread)
