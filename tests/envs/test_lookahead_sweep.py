"""``env.lookahead_sweep``: ``priv/h_ahead_sweep`` holds ``h_{t+dt}`` at every listed distance, checked on
stairs of a known riser against the terrain heights queried at the probe points and against the stairs'
geometry; distances the env cannot measure are refused, naming the value."""

import math

import pytest
import torch

from helpers.sim_fixtures import stairs_terrain
from torchloco import keys
from torchloco.envs.config import EnvConfig
from torchloco.envs.observations import lookahead_points, terrain_ahead

RISER, TREAD, FIRST, STEPS = 0.15, 0.40, 1.0, 8  # [m], [m], [m], treads
SWEEP = (0.05, 0.15, 0.25, 0.35)
BACK = 0.05  # [m] the second probe point lies this far behind the first


def stairs_height(kind: str, x: float) -> float:
    """Terrain height [m] at ``x`` on unchamfered stairs of RISER x TREAD from FIRST (torchloco.sim.terrain)."""
    i = math.floor((x - FIRST) / TREAD)  # index of the tread x lies on (negative: before the first riser)
    if kind == "stairs_up":
        return 0.0 if i < 0 else RISER * min(i + 1, STEPS)
    # stairs down: box i spans up to riser i at height (STEPS - i) * RISER; x on a riser belongs to the higher tread
    j = max(math.ceil((x - FIRST) / TREAD), 0)
    return RISER * (STEPS - j) if j <= STEPS - 1 else 0.0


@pytest.fixture(scope="module")
def stepped():
    """Two robots in front of a riser (up, down) after one control step, with the sweep's observation."""
    from torchloco.envs.locomotion import LocomotionEnv

    cfg = EnvConfig(
        num_envs=2,
        episode_length=60,
        push_force=(0.0, 0.0),
        randomization={"enabled": False},
        lookahead=0.15,
        lookahead_sweep=SWEEP,
        terrain={"mix": {"stairs_up": 1, "stairs_down": 1}, "first_step": FIRST, "num_steps": STEPS},
    )
    env = LocomotionEnv(cfg)
    kinds = ["stairs_up", "stairs_down"]
    env.sim.set_terrain(env.sim.all_worlds, stairs_terrain(env.cfg.terrain, kinds, height=RISER, length=TREAD))
    td = env.reset()
    # Front feet sit ~0.17 m ahead of the trunk: the riser at x = 1.0 lies between the probe points of
    # d = 0.15 for the first robot (feet ~0.87) and of d = 0.35 for the second (feet ~0.68).
    start = torch.tensor([[0.70, 0.0, 0.31], [0.51, 0.0, 0.31 + STEPS * RISER]])
    env.sim.reset(env.sim.all_worlds, base_pos=start)
    nxt = env.step(td.set(keys.ACTION, torch.zeros(2, 12)))["next"]
    yield env, kinds, nxt
    env.close()


def test_sweep_has_one_entry_per_distance_and_its_first_matches_h_ahead(stepped):
    env, _, nxt = stepped
    sweep = nxt[keys.TERRAIN_AHEAD_SWEEP]
    assert sweep.shape == (2, len(SWEEP), 2)
    assert env.observation_spec[keys.TERRAIN_AHEAD_SWEEP].shape == (2, len(SWEEP), 2)
    torch.testing.assert_close(sweep[:, SWEEP.index(env.cfg.lookahead)], nxt[keys.TERRAIN_AHEAD], rtol=0, atol=0)


def test_sweep_matches_the_terrain_heights_at_each_distance(stepped):
    env, _, nxt = stepped
    sim = env.sim
    feet, yaw = sim.foot_pos[..., :2], sim.rpy[:, 2]
    for i, d in enumerate(SWEEP):
        pts = lookahead_points(feet, yaw, d)  # [N, 2 feet, (ahead, behind), xy]
        heights = sim.height(sim.all_worlds[:, None, None], pts)
        want = terrain_ahead(heights, env.cfg.terrain_dead_band)
        torch.testing.assert_close(nxt[keys.TERRAIN_AHEAD_SWEEP][:, i], want, rtol=0, atol=1e-6, msg=f"distance {d} m")


def test_sweep_matches_the_stairs_geometry(stepped):
    """The same numbers from the stairs' shape alone: a riser of 0.15 m between the probe points reads
    +-0.15 (up / down), anything else 0 (treads are flat; differences below the 8 cm band are zeroed)."""
    env, kinds, nxt = stepped
    sweep = nxt[keys.TERRAIN_AHEAD_SWEEP]
    feet, yaw = env.sim.foot_pos[..., :2].cpu(), env.sim.rpy[:, 2].cpu()
    seen = {}
    for w, kind in enumerate(kinds):
        for foot in range(2):  # the front feet
            for i, d in enumerate(SWEEP):
                x = float(feet[w, foot, 0])
                c = math.cos(float(yaw[w]))
                ahead, behind = x + d * c, x + (d - BACK) * c
                if min(abs((p - FIRST) / TREAD - round((p - FIRST) / TREAD)) * TREAD for p in (ahead, behind)) < 2e-3:
                    continue  # a probe point on a riser's edge: either height is right
                want = stairs_height(kind, ahead) - stairs_height(kind, behind)
                want = 0.0 if abs(want) < env.cfg.terrain_dead_band else want
                assert float(sweep[w, i, foot]) == pytest.approx(want, abs=1e-5), (kind, foot, d, x)
                seen[(w, d)] = seen.get((w, d), 0.0) + abs(want)
    # the setup is not trivial: each robot has the riser between its probe points at one distance only
    assert seen[(0, 0.15)] > 0 and seen[(1, 0.35)] > 0
    assert seen[(0, 0.05)] == seen[(0, 0.35)] == seen[(1, 0.05)] == seen[(1, 0.15)] == 0
    assert torch.all(sweep[0, 1] > 0.1) and torch.all(sweep[1, 3] < -0.1)  # up: higher ahead; down: lower


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"lookahead": 0.01}, r"lookahead = 0.01; expected >= 0.05 \[m\]"),
        ({"lookahead": 0.0}, r"lookahead = 0.0; expected >= 0.05 \[m\]"),
        ({"lookahead_sweep": (0.05, 0.15, 0.02)}, r"lookahead_sweep = \[0.05, 0.15, 0.02\]: \[0.02\] below 0.05 \[m\]"),
    ],
)
def test_a_lookahead_the_env_cannot_measure_is_a_clear_error(kwargs, message):
    with pytest.raises(ValueError, match=message):
        EnvConfig(**kwargs)
    with pytest.raises(ValueError, match=message):  # as Hydra passes it (env.lookahead=0.01)
        EnvConfig.from_mapping({k: list(v) if isinstance(v, tuple) else v for k, v in kwargs.items()})
