"""Draw the simulation figures of docs/simulation.md (needs matplotlib):

    python docs/figures/make_sim_figures.py

terrain_profiles.png: the height query along each lane for every terrain kind;
camera_frames.png: what the egocentric camera sees (grayscale and depth) on flat ground and stairs.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from torchloco.sim.config import TERRAIN_KINDS, CameraConfig, SimConfig, TerrainConfig  # noqa: E402
from torchloco.sim.terrain import HeightMap, box_layout, fractal_heightfield, sample_terrain  # noqa: E402

HERE = Path(__file__).parent


def terrain_profiles() -> None:
    cfg = TerrainConfig(mix={k: 1.0 for k in TERRAIN_KINDS}, chamfer=0.025, chamfer_fraction=1.0, rough_samples=200)
    params = sample_terrain(cfg, len(TERRAIN_KINDS), torch.Generator().manual_seed(2), kinds=list(TERRAIN_KINDS))
    params.step_height[:] = 0.15
    params.step_length[:] = 0.4
    params.chamfered[:] = True
    hfield = fractal_heightfield(cfg, seed=0)
    origin = torch.cat([params.rough_offset, torch.where(params.kind == 5, 0.0, -20.0)[:, None]], -1)
    hm = HeightMap(cfg, hfield)
    hm.set_layout(box_layout(params, cfg), origin)
    x = torch.linspace(-0.5, 6.0, 1300)
    fig, axes = plt.subplots(2, 3, figsize=(11, 4.5), sharex=True)
    for i, (kind, ax) in enumerate(zip(TERRAIN_KINDS, axes.flat)):
        z = hm.height(torch.full((len(x),), i), torch.stack([x, torch.zeros_like(x)], -1))
        ax.fill_between(x.numpy(), z.numpy(), -0.05, color="0.6")
        ax.plot([0], [float(z[np.argmin(abs(x.numpy()))]) + 0.3], "o", color="C3", label="trunk at start")
        ax.set_title(kind)
        ax.set_ylim(-0.05, 1.5)
        ax.set_aspect("equal")
    axes[0, 0].legend(loc="upper left", fontsize=8)
    for ax in axes[1]:
        ax.set_xlabel("x along the lane [m]")
    fig.suptitle("Terrain kinds (risers 0.15 m, treads 0.40 m, 2.5 cm chamfers; the robot walks +x)")
    fig.tight_layout()
    fig.savefig(HERE / "terrain_profiles.png", dpi=90)


def camera_frames() -> None:
    from torchloco.sim.simulator import Simulator

    tc = TerrainConfig(mix={"flat": 1.0, "stairs_up": 1.0, "stairs_down": 1.0}, first_step=0.7)
    params = sample_terrain(tc, 3, torch.Generator().manual_seed(0), kinds=["flat", "stairs_up", "stairs_down"])
    params.step_height[:] = 0.15
    params.step_length[:] = 0.4
    sim = Simulator(SimConfig(num_worlds=3, terrain=tc, camera=CameraConfig(width=160, height=120)), terrain=params)
    sim.reset(sim.all_worlds)
    for _ in range(30):
        sim.step()
    frames = sim.camera.render()
    fig, axes = plt.subplots(2, 3, figsize=(10, 5.2))
    for i, name in enumerate(["flat", "stairs up", "stairs down"]):
        axes[0, i].imshow(frames["gray"][i].numpy(), cmap="gray", vmin=0, vmax=255)
        axes[0, i].set_title(f"{name}: grayscale")
        im = axes[1, i].imshow(frames["depth"][i].numpy(), cmap="viridis", vmin=0, vmax=4)
        axes[1, i].set_title("depth [m]")
    for ax in axes.flat:
        ax.axis("off")
    fig.colorbar(im, ax=axes[1].tolist(), shrink=0.8)
    fig.savefig(HERE / "camera_frames.png", dpi=80)


if __name__ == "__main__":
    terrain_profiles()
    camera_frames()
    print("wrote", HERE / "terrain_profiles.png", HERE / "camera_frames.png")
