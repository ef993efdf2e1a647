"""Physics that must hold for the simulation core to be trusted."""

import pytest
import torch

from torchloco.sim.config import CameraConfig, SimConfig, TerrainConfig
from torchloco.sim.randomization import nominal_domain

from helpers.sim_fixtures import flat_sim, stairs_terrain  # noqa: F401


def _run(sim, steps):
    for _ in range(steps):
        sim.step()


def test_a1_stands_on_flat_ground_for_3_s(flat_sim):
    sim = flat_sim
    sim.reset(sim.all_worlds)
    _run(sim, 100)  # the drop from the start height settles within ~1 s
    feet0 = sim.foot_pos.clone()
    _run(sim, 200)  # 3 s at 100 Hz in all
    z = sim.base_pos[:, 2]
    assert torch.all((z > 0.26) & (z < 0.32)), z
    slip = (sim.foot_pos[..., :2] - feet0[..., :2]).norm(dim=-1)
    assert slip.max() < 0.005, slip  # [m] no foot slides while standing
    assert sim.foot_contact.all()
    # All the weight rests on the feet: ~12.4 kg * 9.81.
    total = sim.foot_force[..., 2].sum(-1)
    assert torch.allclose(total, torch.full_like(total, 12.45 * 9.81), rtol=0.05), total
    assert not sim.body_contact.any()
    assert not sim.exploded().any()


def test_body_contact_names_the_links_that_touch(flat_sim):
    sim = flat_sim
    sim.reset(sim.all_worlds)
    names = sim.contact_link_names
    assert "trunk" in names and not any(n.endswith(("_foot", "_calf")) for n in names)  # calves may touch (a1.py)
    lying = torch.tensor([[0.0, 2.6, -2.6] * 4])  # legs folded up: the robot sinks onto its trunk and thighs
    sim.joint_targets[:] = lying
    _run(sim, 150)
    links = sim.body_contact_links
    assert links.shape == (4, len(names))
    assert torch.equal(sim.body_contact, links.any(-1)) and sim.body_contact.all()
    touching = {names[i] for i in links.any(0).nonzero().flatten().tolist()}
    assert touching and touching <= {n for n in names if n.startswith(("trunk", "F", "R"))}, touching


def test_partial_reset_leaves_other_worlds_bit_identical(flat_sim):
    sim = flat_sim
    sim.reset(sim.all_worlds)
    sim.joint_targets[:] = sim.default_joint_q + 0.2 * torch.randn(4, 12, generator=torch.Generator().manual_seed(1))
    _run(sim, 30)
    q, qd, body = sim._q_all.clone(), sim._qd_all.clone(), sim._body_q.clone()
    sim.reset(torch.tensor([1]))
    others = torch.tensor([0, 2, 3])
    assert torch.equal(sim._q_all[others], q[others])
    assert torch.equal(sim._qd_all[others], qd[others])
    assert torch.equal(sim._body_q[others], body[others])
    assert torch.allclose(sim.joint_q[1], sim.default_joint_q)
    assert torch.all(sim._qd_all[1] == 0)


def test_mask_reset_matches_an_explicit_pose_reset(flat_sim):
    # reset_where (device mask, the GPU path) and reset with an explicit start pose (indexed writes)
    # put a world in the same state and leave the others alone.
    sim = flat_sim
    sim.reset(sim.all_worlds)
    gen = torch.Generator().manual_seed(2)
    sim.joint_targets[:] = sim.default_joint_q + 0.2 * torch.randn(4, 12, generator=gen)
    _run(sim, 20)
    saved = [t.clone() for t in (sim._q_all, sim._qd_all, sim._body_q, sim.joint_targets)]
    ids = torch.tensor([0, 3])
    sim.reset(ids, base_pos=sim.start_pose(ids))
    by_index = [t.clone() for t in (sim._q_all, sim._qd_all, sim._body_q, sim.joint_targets)]
    for t, v in zip((sim._q_all, sim._qd_all, sim._body_q, sim.joint_targets), saved):
        t.copy_(v)
    sim.reset_where(torch.tensor([True, False, False, True]))
    for a, b in zip(by_index, (sim._q_all, sim._qd_all, sim._body_q, sim.joint_targets)):
        assert torch.equal(a, b)
    assert torch.equal(sim._q_all[1:3], saved[0][1:3])
    with pytest.raises(ValueError, match="reset mask"):
        sim.reset_where(torch.tensor([1, 0, 0, 1]))


def test_graph_replay_matches_plain_stepping():
    from torchloco.sim.simulator import Simulator

    runs = []
    for graph in (False, True):
        sim = Simulator(SimConfig(num_worlds=2, terrain=TerrainConfig(mix={"flat": 1.0}), cpu_graph=graph))
        sim.reset(sim.all_worlds)
        gen = torch.Generator().manual_seed(0)
        for _ in range(10):
            sim.step(sim.default_joint_q + 0.3 * torch.randn(2, 12, generator=gen))
        runs.append(sim._q_all.clone())
    assert torch.equal(runs[0], runs[1])


def test_exploded_world_is_reported_and_recovers_after_reset(flat_sim):
    sim = flat_sim
    sim.reset(sim.all_worlds)
    sim._qd_all[2, 0] = float("nan")
    assert sim.exploded().tolist() == [False, False, True, False]
    sim.reset(torch.tensor([2]))
    _run(sim, 5)
    assert not sim.exploded().any()
    assert torch.isfinite(sim._q_all).all()


def test_payload_lowers_the_trunk_and_friction_resists_sliding():
    from torchloco.sim.simulator import Simulator

    sim = Simulator(SimConfig(num_worlds=2, terrain=TerrainConfig(mix={"flat": 1.0}), contact_sensors=False))
    _run(sim, 3)  # changes after the graph capture must reach the captured physics too
    dom = nominal_domain(2, 12, 45.0, 0.6)
    dom.payload[:] = torch.tensor([0.0, 4.0])
    dom.friction[:] = torch.tensor([0.1, 1.5])
    sim.apply_domain(sim.all_worlds, dom)
    sim.reset(sim.all_worlds)
    _run(sim, 100)
    z = sim.base_pos[:, 2].clone()
    assert z[1] < z[0] - 0.005, z  # the heavier robot sags on its PD springs
    # Kick both sideways: the low-friction robot slides further.
    x0 = sim.base_pos[:, 1].clone()
    sim.base_lin_vel_w[:, 1] = 1.5
    _run(sim, 50)
    slide = (sim.base_pos[:, 1] - x0).abs()
    assert slide[0] > slide[1] + 0.02, slide


def test_a1_stands_on_a_stair_tread_at_the_tread_height():
    from torchloco.sim.simulator import Simulator

    tc = TerrainConfig(mix={"stairs_up": 1.0}, num_steps=4)
    params = stairs_terrain(tc, ["stairs_up"], height=0.15, length=0.6)
    sim = Simulator(SimConfig(num_worlds=1, terrain=tc), terrain=params)
    # Middle of the third tread: riser 2 at first_step + 2 * 0.6, top at 3 * 0.15.
    x = tc.first_step + 2 * 0.6 + 0.3
    tread = 3 * 0.15
    sim.reset([0], base_pos=torch.tensor([[x, 0.0, tread + 0.31]]))
    _run(sim, 150)
    assert abs(float(sim.height([0], sim.base_pos[:, :2])) - tread) < 1e-6
    height_above = float(sim.base_pos[0, 2]) - tread
    assert 0.26 < height_above < 0.32, height_above
    assert torch.allclose(sim.foot_pos[0, :, 2], torch.full((4,), tread + 0.02), atol=0.006)


def test_camera_sees_a_step_edge():
    from torchloco.sim.simulator import Simulator

    tc = TerrainConfig(mix={"flat": 1.0, "stairs_up": 1.0}, first_step=0.6)
    params = stairs_terrain(tc, ["flat", "stairs_up"], height=0.2, length=0.4)
    sim = Simulator(
        SimConfig(num_worlds=2, terrain=tc, camera=CameraConfig(width=32, height=24), contact_sensors=False),
        terrain=params,
    )
    sim.reset(sim.all_worlds)
    sim.step()
    frames = sim.camera.render()
    depth, gray = frames["depth"], frames["gray"]
    assert depth.shape == (2, 24, 32) and gray.dtype == torch.uint8
    # The riser 0.6 m ahead is nearer than the flat ground seen through the same pixels.
    diff = (depth[0] - depth[1]).abs()
    assert diff.max() > 0.2
    assert (depth[1] < depth[0] - 0.05).float().mean() > 0.1
    # Re-aiming the camera (the prism test) changes the picture.
    sim.camera.set_mount(yaw=0.52)
    turned = sim.camera.render()["depth"]
    assert (turned[1] - depth[1]).abs().max() > 0.05


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"num_worlds": 0}, "num_worlds"),
        ({"device": "tpu"}, "device"),
        ({"terrain": {"mix": {"lava": 1.0}}}, "unknown terrain kind 'lava'"),
        ({"terrain": {"step_height": (-0.1, 0.2)}}, "step_height"),
        ({"substeps": 0}, "substeps"),
    ],
)
def test_bad_configuration_gets_a_clear_error(kwargs, message):
    with pytest.raises(ValueError, match=message):
        SimConfig(**kwargs)


def test_missing_joint_names_the_joint():
    from torchloco.robots import get_robot
    from torchloco.sim.scene import build_robot

    spec = get_robot(
        {"base": "a1", "joint_names": ["FR_hip_joint"] * 11 + ["FR_knee_joint"], "default_joint_q": [0.0] * 12}
    )
    with pytest.raises(ValueError, match="FR_knee_joint"):
        build_robot(spec)


def test_cuda_device_without_cuda_is_refused(monkeypatch):
    from torchloco.sim.simulator import Simulator

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)

    with pytest.raises(ValueError, match="CUDA is not available"):
        Simulator(SimConfig(num_worlds=1, device="cuda:0"))


def test_dropped_constraints_are_counted_not_printed(flat_sim, capfd):
    """Too few constraint rows (njmax) drop contacts: the simulator counts the substeps where that
    happened per world, instead of MuJoCo Warp printing a line per world and substep."""
    from torchloco.sim.contacts import overflow_names
    from torchloco.sim.simulator import Simulator

    tight = Simulator(SimConfig(num_worlds=2, terrain=TerrainConfig(mix={"flat": 1.0}), njmax=8, nconmax=4))
    tight.reset(tight.all_worlds)  # Newton raises njmax to what the start needs (16 rows: four feet)
    lying = torch.tensor([[0.0, 2.6, -2.6] * 4]).repeat(2, 1)  # legs folded: trunk and thighs touch down too
    for _ in range(100):
        tight.step(lying)
    assert tight.overflow_share() > 0.1
    bits = int(tight.overflow_bits[0]) | int(tight.overflow_bits[1])
    assert "nefc" in overflow_names(bits)
    assert tight.substeps_counted == 100 * tight.cfg.substeps
    tight.clear_overflow()
    assert tight.overflow_share() == 0.0 and not tight.overflow_substeps.any()

    flat_sim.reset(flat_sim.all_worlds)
    flat_sim.clear_overflow()
    _run(flat_sim, 50)
    assert flat_sim.overflow_share() == 0.0  # the default capacity holds a standing robot
    assert "overflow" not in capfd.readouterr().out


def test_a_down_stairs_world_keeps_the_configured_solver_capacity():
    """Bug: every robot was built at (0, 0, start_height), inside a down-stairs flight, and MuJoCo Warp
    sized its buffers for that start (njmax 64 -> 2896, nconmax 24 -> 740 per world: 3-4x slower)."""
    from torchloco.sim.simulator import Simulator

    sim = Simulator(SimConfig(num_worlds=2, terrain=TerrainConfig(mix={"stairs_down": 1.0})))
    assert sim.solver.mjw_data.njmax == sim.cfg.njmax
    ground = sim.height(sim.all_worlds, torch.zeros(2, 2))
    assert torch.all(ground > 0.2)  # the origin is on the top step
    assert torch.allclose(sim.base_pos[:, 2], ground + sim.spec.start_height)
