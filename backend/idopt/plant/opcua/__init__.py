"""Plants over OPC UA (IEC 62541, with asyncua): a run's plant behind a plant's OPC UA server
(:class:`OpcUaPlant`, configured by :class:`OpcUaConnection`), and a simulated plant served over
OPC UA (:class:`PlantServer`, ``idopt plant-server``)."""

from idopt.plant.opcua.config import (
    PLANT_NAMESPACE,
    Mode,
    NodeMap,
    OpcUaConnection,
    PlantConnection,
    Security,
    SetpointLimit,
    Timing,
    Validity,
    standard_node_map,
)
from idopt.plant.opcua.limits import LimitedSetpoints, limit_setpoints
from idopt.plant.opcua.plant import OpcUaPlant
from idopt.plant.opcua.server import PlantServer, PlantServerThread, ServerSecurity

__all__ = [
    "PLANT_NAMESPACE",
    "LimitedSetpoints",
    "Mode",
    "NodeMap",
    "OpcUaConnection",
    "OpcUaPlant",
    "PlantConnection",
    "PlantServer",
    "PlantServerThread",
    "Security",
    "ServerSecurity",
    "SetpointLimit",
    "Timing",
    "Validity",
    "limit_setpoints",
    "standard_node_map",
]
