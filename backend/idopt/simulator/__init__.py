"""The plant side of a cycle: simulated plant with noise and probes, or recorded observations."""

from idopt.simulator.noise import NoiseSource, RecordedNoise, SeededNoise
from idopt.simulator.plant import Observation, PlantFailure, PlantTruth, SimulatedPlant

__all__ = ["NoiseSource", "Observation", "PlantFailure", "PlantTruth", "RecordedNoise", "SeededNoise",
           "SimulatedPlant"]
