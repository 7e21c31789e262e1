"""The demo's simulated plant served over OPC UA beside the service (``idopt serve --plant-server
SCENARIO``, ``IDOPT_PLANT_SERVER``): the same plant code as a run, reached like a real plant."""

from __future__ import annotations

import logging
from typing import Any

from idopt.api.config import ServiceSettings
from idopt.plant.opcua import PlantServer, PlantServerThread
from idopt.scenario import load_scenario

log = logging.getLogger(__name__)


def start_plant_server(settings: ServiceSettings) -> PlantServerThread | None:
    """Start the configured plant server (None when there is none); its errors stop the start-up."""
    if not settings.plant_server:
        return None
    scenario = load_scenario(settings.plant_server)
    server = PlantServer.from_scenario(
        scenario,
        seed=settings.plant_server_seed,
        endpoint=settings.plant_server_endpoint,
        settle=settings.plant_server_settle,
        period=settings.plant_server_period,
    )
    thread = PlantServerThread(server).start()
    log.warning(
        "simulated plant %s served over OPC UA at %s (no security: a loopback demo)", scenario.name, server.endpoint
    )
    return thread


def describe(thread: PlantServerThread) -> dict[str, Any]:
    """What the page and scripts need to run against it: its facts and the ``plant`` of a run."""
    server = thread.server
    return {
        "scenario": server.info.get("Scenario"),
        "case": server.info.get("Case"),
        "seed": server.info.get("Seed"),
        "endpoint": server.endpoint,
        "cycle": server.counter,
        "settle": server.settle,
        "period": server.period,
        "plant": {"opcua": {"endpoint": server.endpoint, "mode": "supervised"}},
    }


__all__ = ["describe", "start_plant_server"]
