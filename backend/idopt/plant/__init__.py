"""The plant side of the loop: what a steady-state cycle of a plant yields, the protocol every
plant implements (simulated, recorded, external, OPC UA in :mod:`idopt.plant.opcua`), and the
recorded and external plants."""

from idopt.plant.external import ExternalPlant
from idopt.plant.observation import Observation, PlantTruth, Reading
from idopt.plant.protocol import Plant, PlantFailure, PlantUnavailable
from idopt.plant.recorded import RecordedCycle, RecordedPlant, ReplayError

__all__ = [
    "ExternalPlant",
    "Observation",
    "Plant",
    "PlantFailure",
    "PlantTruth",
    "PlantUnavailable",
    "Reading",
    "RecordedCycle",
    "RecordedPlant",
    "ReplayError",
]
