"""LocomotionEnv behaviour: specs, resets, rewards, terminations, seeding, terrain geometry, curriculum."""

import math

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from torchloco import keys
from torchloco.envs.config import CurriculumConfig, EnvConfig
from torchloco.envs.curriculum import Curriculum
from torchloco.envs.rewards import REWARD_TERMS, RewardContext, RewardFunction

SMALL = dict(num_envs=4, episode_length=60, push_force=(0.0, 0.0))


def _env(**kw):
    from torchloco.envs.locomotion import LocomotionEnv

    return LocomotionEnv(EnvConfig(**{**SMALL, **kw}))


@pytest.mark.parametrize(
    "mix",
    [{"flat": 1.0}, {"stairs_up": 0.5, "stairs_down": 0.5}, {"flat": 1, "stairs_up": 1, "incline_up": 1, "rough": 1}],
)
def test_check_env_specs(mix):
    env = _env(terrain={"mix": mix, "rough_samples": 40})
    check_env_specs(env, seed=0)
    td = env.rollout(3, break_when_any_done=False)
    assert td[keys.PROPRIO].shape == (4, 3, 42)
    assert td[keys.EXTRINSICS].shape == (4, 3, 23)
    assert td[keys.TERRAIN_NOW].shape == (4, 3, 2) and td[keys.TERRAIN_AHEAD].shape == (4, 3, 2)
    assert set(td[("next", *keys.REWARD_TERMS)].keys()) == set(RewardFunction("released").names)


@pytest.fixture(scope="module")
def flat_env():
    return _env()


def test_partial_reset_leaves_other_robots_untouched(flat_env):
    env = flat_env
    td = env.reset()
    for _ in range(10):
        td = env.step(td.set(keys.ACTION, 0.3 * torch.randn(4, 12)))["next"]
    before = env.sim._q_all.clone(), env.sim._qd_all.clone(), env._state["command"].clone()
    mask = torch.tensor([False, True, False, False])[:, None]
    from tensordict import TensorDict

    env.reset(TensorDict({keys.RESET: mask}, batch_size=[4]))
    keep = torch.tensor([0, 2, 3])
    assert torch.equal(env.sim._q_all[keep], before[0][keep])
    assert torch.equal(env.sim._qd_all[keep], before[1][keep])
    assert torch.equal(env._state["command"][keep], before[2][keep])
    assert int(env._state["step"][1]) == 0 and int(env._state["step"][0]) == 10


def test_forward_term_matches_hand_computed_value():
    n = 3
    ctx = RewardContext(
        command=torch.tensor([[0.5, 0, 0.2, 0], [0.5, 0, 0, 0], [0.1, 0, -0.3, 0]]),
        lin_vel=torch.tensor([[0.3, 0.1, 0], [0.8, -0.2, 0], [0.1, 0, 0]]),
        ang_vel=torch.tensor([[0, 0, 0.1], [0, 0, 0.0], [0, 0, 0.3]]),
        joint_q=torch.zeros(n, 12),
        prev_joint_q=torch.zeros(n, 12),
        joint_qd=torch.ones(n, 12),
        default_joint_q=torch.zeros(12),
        torque=torch.full((n, 12), 2.0),
        foot_vel=torch.zeros(n, 4, 3),
        foot_contact=torch.ones(n, 4, dtype=torch.bool),
        on_stairs=torch.tensor([False, True, False]),
        downstairs=torch.zeros(n, dtype=torch.bool),
        roll_pitch=torch.tensor([[0.1, 0.2], [0.3, 0.4], [0.0, -0.1]]),
        trunk_height=torch.tensor([0.25, 0.20, 0.30]),
    )
    fn = RewardFunction("released", total_scale=1.0)
    total, terms = fn(ctx)
    assert torch.allclose(terms["forward"], 60.0 * torch.tensor([0.3, 0.5, 0.1]))
    assert torch.allclose(terms["lateral"], -1.0 * torch.tensor([0.1, 0.2, 0.0]))
    # released angular: 35 * (|wz_cmd| - |wz_cmd - wz|)
    assert torch.allclose(terms["angular_tracking"], 35.0 * torch.tensor([0.2 - 0.1, 0.0, 0.3 - 0.6]))
    assert torch.allclose(terms["power"], torch.full((3,), -0.05 * 24.0))
    assert torch.allclose(terms["survival"], torch.tensor([9.0, 18.0, 9.0]))
    assert torch.allclose(total, sum(terms.values()))
    assert "forward_overshoot" not in terms  # off unless asked for
    _, tracking = RewardFunction("released", {"forward_overshoot": -60.0}, total_scale=1.0)(ctx)
    # forward + overshoot = 60 (vx_cmd - |vx_cmd - vx|): the robot at 0.8 m/s for 0.5 asked gets 60 * 0.2
    assert torch.allclose(tracking["forward"] + tracking["forward_overshoot"], 60.0 * torch.tensor([0.3, 0.2, 0.1]))
    paper = RewardFunction("paper", {"survival": 0.0}, total_scale=0.5)
    _, pterms = paper(ctx)
    assert "survival" not in pterms
    assert torch.allclose(pterms["forward"], 0.5 * 65.0 * torch.tensor([0.3, 0.5, 0.1]))
    assert torch.allclose(pterms["angular_error"], 0.5 * -40.0 * torch.tensor([0.1, 0.0, 0.6]))
    # flat_tilt: off unless asked for; roll^2 + pitch^2 on flat ground, nothing on stairs (robot 1)
    assert "flat_tilt" not in terms
    _, tilt = RewardFunction("released", {"flat_tilt": -100.0}, total_scale=1.0)(ctx)
    assert torch.allclose(tilt["flat_tilt"], -100.0 * torch.tensor([0.05, 0.0, 0.01]))
    # flat_low_trunk: off unless asked for; the trunk's shortfall below 0.27 m on flat ground only:
    # 2 cm for robot 0, nothing for robot 1 (stairs, however low) nor robot 2 (above the target)
    assert "flat_low_trunk" not in terms
    _, low = RewardFunction("released", {"flat_low_trunk": -200.0}, total_scale=1.0)(ctx)
    assert torch.allclose(low["flat_low_trunk"], -200.0 * torch.tensor([0.02, 0.0, 0.0]))


def test_unknown_reward_term_or_preset_is_rejected():
    with pytest.raises(ValueError, match="unknown reward term 'speed'"):
        RewardFunction("released", {"speed": 1.0})
    with pytest.raises(ValueError, match="rewards = 'fancy'"):
        EnvConfig(rewards="fancy")
    assert "forward" in REWARD_TERMS


def test_reward_scales_change_mid_run_for_the_terms_computed():
    fn = RewardFunction("released", {"flat_low_trunk": -200.0})
    fn.set_scales({"flat_low_trunk": -600, "survival": 0})
    assert fn.scales["flat_low_trunk"] == -600.0 and fn.scales["survival"] == 0.0
    assert "survival" in fn.names  # a term at 0 stays: the env's spec logs every term it started with
    with pytest.raises(ValueError, match="reward term 'flat_tilt' is not computed here"):
        fn.set_scales({"forward": 1.0, "flat_tilt": -1.0})
    assert fn.scales["forward"] == 60.0  # nothing applied from a rejected change
    with pytest.raises(ValueError, match="reward scale forward='fast' is not a number"):
        fn.set_scales({"forward": "fast"})


def test_flipped_robot_terminates_and_timed_out_robot_truncates():
    from torchloco.sim.math import quat_to_rpy  # noqa: F401

    env = _env(num_envs=2, episode_length=5)
    td = env.reset()
    env.sim.base_quat[0] = torch.tensor([math.sin(0.5), 0.0, 0.0, math.cos(0.5)])  # roll 1 rad
    out = env.step(td.set(keys.ACTION, torch.zeros(2, 12)))["next"]
    assert out[keys.TERMINATED].flatten().tolist() == [True, False]
    assert not out[keys.TRUNCATED].any()
    roll_bit = 1 << keys.TERMINATION_CAUSES.index("roll")
    cause = out[keys.TERMINATION_CAUSE].flatten().tolist()
    assert cause[0] & roll_bit and cause[1] == 0  # the log says which rule ended the episode
    td = env.reset()
    for i in range(5):
        out = env.step(td.set(keys.ACTION, torch.zeros(2, 12)))
        td = out["next"]
    assert td[keys.TRUNCATED].all() and not td[keys.TERMINATED].any() and td[keys.DONE].all()


@pytest.mark.parametrize("gain", [1.0, 0.0])
def test_stairs_yaw_command_holds_the_course_heading(gain):
    from torchloco.sim.terrain import KIND_INDEX

    env = _env(num_envs=4, terrain={"mix": {"flat": 1, "stairs_up": 1}}, commands={"stairs_heading_gain": gain})
    td = env.reset()
    stairs = (td[keys.LOG, "terrain_kind"].flatten() == KIND_INDEX["stairs_up"]).nonzero().flatten().tolist()
    flat = [i for i in range(4) if i not in stairs]
    assert len(stairs) == 2
    before = env._state["command"][:, 2].clone()
    if gain > 0:
        assert torch.all(before[stairs] == 0)  # drawn straight: the robot starts along the course
    yaw = 0.3
    env.sim.base_quat[stairs] = torch.tensor([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])
    out = env.step(td.set(keys.ACTION, torch.zeros(4, 12)))["next"]
    wz = out[keys.COMMAND][:, 2]
    assert torch.equal(wz[flat], before[flat])  # flat ground keeps its drawn yaw rate
    if gain > 0:  # -1 * 0.3 rad, clipped to the stairs range (-0.2, 0.2)
        assert torch.allclose(wz[stairs], torch.full((len(stairs),), -0.2))
    else:
        assert torch.equal(wz[stairs], before[stairs])


@pytest.mark.parametrize("kinds", [("rough", "stairs_up"), ("flat",)])
def test_imitation_mask_marks_the_configured_terrain_kinds(kinds):
    from torchloco.sim.terrain import KIND_INDEX

    env = _env(terrain={"mix": {"flat": 1, "stairs_up": 1}}, imitation_kinds=kinds)
    td = env.reset()
    kind = td[keys.LOG, "terrain_kind"].flatten()
    wanted = torch.isin(kind, torch.tensor([KIND_INDEX[k] for k in kinds]))
    assert 0 < int(wanted.sum()) < 4  # both kinds present
    assert torch.equal(td[keys.IMITATION_MASK].flatten(), wanted)


def test_same_seed_gives_same_first_observations():
    a, b, c = _env(seed=3), _env(seed=3), _env(seed=4)
    ta, tb, tc = a.reset(), b.reset(), c.reset()
    assert torch.equal(ta[keys.PROPRIO], tb[keys.PROPRIO])
    assert torch.equal(ta[keys.EXTRINSICS], tb[keys.EXTRINSICS])
    assert not torch.equal(ta[keys.EXTRINSICS], tc[keys.EXTRINSICS])


def test_lookahead_sign_in_front_of_up_step_and_down_step():
    from torchloco.sim.terrain import sample_terrain

    env = _env(
        num_envs=2,
        terrain={"mix": {"stairs_up": 1, "stairs_down": 1}, "first_step": 1.0},
        randomization={"enabled": False},
    )
    params = sample_terrain(env.cfg.terrain, 2, torch.Generator(), kinds=["stairs_up", "stairs_down"])
    params.step_height[:] = 0.15
    params.chamfered[:] = False
    env.sim.set_terrain(env.sim.all_worlds, params)
    td = env.reset()
    # Front feet sit ~0.17 m ahead of the trunk: with the trunk at 0.70 the riser at x = 1.0 lies
    # between the two probe points (foot + 0.10, foot + 0.15).
    start = torch.tensor([[0.70, 0.0, 0.31], [0.70, 0.0, 0.31 + 8 * 0.15]])
    env.sim.reset(env.sim.all_worlds, base_pos=start)
    td = env.step(td.set(keys.ACTION, torch.zeros(2, 12)))["next"]
    ahead = td[keys.TERRAIN_AHEAD]
    assert torch.all(ahead[0] > 0.1), ahead  # up-step: the point ahead is higher
    assert torch.all(ahead[1] < -0.1), ahead  # down-step: lower
    assert torch.all(td[keys.TERRAIN_NOW] == 0)  # all four feet on the same tread


def test_curriculum_advances_and_resumes_from_saved_state():
    cfg = CurriculumConfig(enabled=True, flat_steps=100, level_steps=50, levels=(0.10, 0.13, 0.16))
    cur = Curriculum(cfg, {"flat": 0.1, "stairs_up": 0.9})
    assert cur.mix() == {"flat": 1.0} and cur.level == -1
    assert cur.update(120) and cur.level == 0
    assert cur.mix()["flat"] == pytest.approx(0.1) and cur.height_range((0.1, 0.23)) == (0.10, 0.10)
    assert cur.update(260) and cur.level == 2
    assert not cur.update(10_000)  # capped at the last level
    saved = cur.state_dict()
    resumed = Curriculum(cfg, {"flat": 0.1, "stairs_up": 0.9})
    resumed.load_state_dict(saved)
    assert resumed.level == 2 and resumed.height_range((0.1, 0.23)) == (0.10, 0.16)


def test_curriculum_keeps_the_flat_share_of_the_mix():
    # The flat weight of terrain.mix was silently replaced by flat_fraction's 0.1 once stairs began.
    cfg = CurriculumConfig(enabled=True, flat_steps=10, level_steps=10)
    cur = Curriculum(cfg, {"flat": 0.2, "stairs_up": 0.4, "stairs_down": 0.4})
    cur.update(15)
    assert cur.mix() == pytest.approx({"flat": 0.2, "stairs_up": 0.4, "stairs_down": 0.4})
    cur = Curriculum(cfg, {"flat": 1.0, "stairs_up": 3.0})  # weights need not sum to 1
    cur.update(15)
    assert cur.mix() == pytest.approx({"flat": 0.25, "stairs_up": 0.75})
    cur = Curriculum(cfg, {"stairs_up": 1.0})  # no flat kind: no flat worlds
    cur.update(15)
    assert cur.mix() == {"stairs_up": 1.0, "flat": 0.0}
    set_share = Curriculum(CurriculumConfig(enabled=True, flat_steps=10, flat_fraction=0.3), {"stairs_up": 1.0})
    set_share.update(15)
    assert set_share.mix() == pytest.approx({"stairs_up": 0.7, "flat": 0.3})


def test_flat_fraction_that_contradicts_the_mix_is_an_error():
    mix = {"mix": {"flat": 0.2, "stairs_up": 0.4, "stairs_down": 0.4}}
    with pytest.raises(ValueError, match=r"curriculum.flat_fraction = 0.1 but terrain.mix = .* gives flat ground 0.2"):
        EnvConfig(terrain=mix, curriculum={"enabled": True, "flat_fraction": 0.1})
    EnvConfig(terrain=mix, curriculum={"enabled": True, "flat_fraction": 0.2})  # agreeing is fine
    EnvConfig(terrain=mix, curriculum={"enabled": False, "flat_fraction": 0.1})  # unused without the curriculum


def test_env_curriculum_gives_new_terrain_on_reset():
    env = _env(
        num_envs=4,
        terrain={"mix": {"flat": 0.25, "stairs_up": 0.75}},
        curriculum={"enabled": True, "flat_steps": 10, "level_steps": 10, "flat_fraction": 0.25},
    )
    env.reset()
    assert env.terrain_kinds() == ["flat"] * 4
    assert env.curriculum_update(15)
    env.reset()
    assert sorted(env.terrain_kinds()) == ["flat", "stairs_up", "stairs_up", "stairs_up"]
    assert env.curriculum_state() == {"frames": 15, "level": 0}


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"num_envs": 0}, "num_envs"),
        ({"episode_length": 1}, "episode_length"),
        ({"action_delay": -1}, "action_delay"),
        ({"action_scale": (0.4, 0.8)}, r"action_scale = \(0.4, 0.8\); expected a number > 0 \[rad\] or three of them"),
        ({"action_scale": 0.0}, "action_scale = 0.0"),
        ({"lookahead": 0.01}, "lookahead"),
        ({"terrain": {"mix": {"moon": 1.0}}}, "unknown terrain kind 'moon'"),
        ({"commands": {"vx": (0.5, 0.1)}}, "commands.vx"),
        ({"curriculum": {"flat_fraction": 2.0}}, "flat_fraction"),
        ({"terrain": {"colour": "red"}}, r"TerrainConfig: unknown keys \['colour'\]"),
        ({"imitation_kinds": ["stairs"]}, "imitation_kinds"),
    ],
)
def test_bad_config_values_get_clear_errors(kwargs, message):
    with pytest.raises(ValueError, match=message):
        EnvConfig(**kwargs)


@pytest.mark.parametrize("scale, per_leg", [(0.3, [0.3, 0.3, -0.3]), ((0.45, 0.8, 0.7), [0.45, 0.8, -0.7])])
def test_action_scale_per_joint_sets_the_joint_targets(scale, per_leg):
    env = _env(action_scale=scale, action_delay=0)
    td = env.reset()
    td.set(keys.ACTION, torch.tensor([1.0, 1.0, -1.0] * 4).expand(4, 12))  # calves flexed: within their range
    env.step(td)
    offset = env.sim.joint_targets - env.sim.default_joint_q
    torch.testing.assert_close(offset, torch.tensor(per_leg * 4).expand(4, 12))


def test_joint_targets_stop_at_the_joint_limits():
    # default calf -1.5 rad + 0.8 would pass the A1's calf stop at -0.916 rad
    env = _env(action_scale=0.8, action_delay=0)
    td = env.reset()
    td.set(keys.ACTION, torch.ones(4, 12))
    env.step(td)
    lower, upper = env.sim.joint_limits
    targets = env.sim.joint_targets
    assert torch.all(targets <= upper) and torch.all(targets >= lower)
    torch.testing.assert_close(targets[:, 2::3], upper[2::3].expand(4, 4))  # calves at their stop
    torch.testing.assert_close(targets[:, 1::3], (env.sim.default_joint_q[1::3] + 0.8).expand(4, 4))  # thighs free


def test_episode_ids_are_unique_across_workers():
    a = _env(num_envs=2, episode_id_offset=0, episode_id_stride=2)
    b = _env(num_envs=2, episode_id_offset=1, episode_id_stride=2)
    ids = []
    for env in (a, b):
        td = env.reset()
        ids += td[keys.EPISODE_ID].flatten().tolist()
        from tensordict import TensorDict

        td = env.reset(TensorDict({keys.RESET: torch.tensor([[True], [False]])}, batch_size=[2]))
        ids += td[keys.EPISODE_ID].flatten().tolist()[:1]
    assert len(ids) == len(set(ids)) == 6


def test_camera_frames_refresh_at_the_camera_rate():
    env = _env(num_envs=2, camera={"width": 16, "height": 12}, camera_rate=15.0)
    td = env.reset()
    fresh = [bool(td[keys.CAMERA_IS_NEW].all())]
    for _ in range(20):
        td = env.step(td.set(keys.ACTION, torch.zeros(2, 12)))["next"]
        fresh.append(bool(td[keys.CAMERA_IS_NEW].any()))
    assert sum(fresh) == 3  # 0.2 s at 15 Hz: frames at t = 0, 0.067, 0.133 s
    assert td[keys.CAMERA_GRAY].shape == (2, 12, 16) and td[keys.CAMERA_DEPTH].dtype == torch.float32


def test_push_changes_velocity_by_impulse_over_robot_mass():
    env = _env(num_envs=2, push_force=(500.0, 500.0), push_every=1)
    env.reset()
    env._state["command"][:, 0] = torch.tensor([0.0, 0.5])  # only slow-commanded robots are pushed
    before = env.sim.base_lin_vel_w.clone()
    env.events.timers[2] = 0  # both push timers due: the periodic pass pushes the slow-commanded robot only
    env.events.run_due()
    dv = (env.sim.base_lin_vel_w - before)[:, :2].norm(dim=-1)
    mass = env.sim.robot_mass()
    assert float(mass[0]) == pytest.approx(12.45, abs=0.05 + float(env.sim.domain.payload[0].abs()))
    assert float(dv[0]) == pytest.approx(500.0 * env.sim.control_dt / float(mass[0]), rel=1e-4)
    assert float(dv[1]) == 0.0
