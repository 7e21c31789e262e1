"""The simulated plant: steady-state solves with noise and finite-difference probes."""

from idopt.simulator.noise import NoiseSource, RecordedNoise, SeededNoise
from idopt.simulator.plant import SimulatedPlant

__all__ = ["NoiseSource", "RecordedNoise", "SeededNoise", "SimulatedPlant"]
