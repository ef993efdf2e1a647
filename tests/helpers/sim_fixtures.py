import pytest
import torch

from torchloco.sim.config import SimConfig, TerrainConfig
from torchloco.sim.terrain import sample_terrain


@pytest.fixture(scope="module")
def flat_sim():
    from torchloco.sim.simulator import Simulator

    sim = Simulator(SimConfig(num_worlds=4, terrain=TerrainConfig(mix={"flat": 1.0})))
    sim.reset(sim.all_worlds)
    return sim


def stairs_terrain(cfg: TerrainConfig, kinds, height=0.15, length=0.4):
    params = sample_terrain(cfg, len(kinds), torch.Generator().manual_seed(0), kinds=kinds)
    params.step_height[:] = height
    params.step_length[:] = length
    params.chamfered[:] = False
    return params
