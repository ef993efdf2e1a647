"""Simulation layer: Newton worlds, terrain, stepping, views, resets, randomisation, camera.

Knows nothing of RL (never imports ``envs``, ``modules`` or ``trainers``).
"""

from torchloco.sim.config import TERRAIN_KINDS, CameraConfig, SimConfig, TerrainConfig
from torchloco.sim.randomization import DomainParams, RandomizationConfig, sample_domain
from torchloco.sim.terrain import TerrainParams, sample_terrain


def __getattr__(name):  # the simulator imports Newton/Warp: load it on first use
    if name == "Simulator":
        from torchloco.sim.simulator import Simulator

        return Simulator
    raise AttributeError(name)


__all__ = [
    "TERRAIN_KINDS",
    "CameraConfig",
    "DomainParams",
    "RandomizationConfig",
    "SimConfig",
    "Simulator",
    "TerrainConfig",
    "TerrainParams",
    "sample_domain",
    "sample_terrain",
]
