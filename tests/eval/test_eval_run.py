"""Evaluation stage pieces: exact episode counting, policy loading (checkpoint and export), config, pictures.

No simulator here (the stand-in env and hand-built traces); ``tests/recipes/test_blind_recipe.py``
runs the stage end to end on the real env.
"""

import math

import cv2
import numpy as np
import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule

from helpers.checkpoints import save_small_checkpoint
from helpers.point_env import PointEnv
from torchloco import keys
from torchloco.deploy.export import export_policy
from torchloco.eval.render import Trace, side_view, top_view, write_strip, write_video
from torchloco.eval.config import EvalConfig, command_differences, eval_config, eval_env_config, with_policy_actuation
from torchloco.eval.policy import LoadedPolicy
from torchloco.eval.report import CLIMB_MIN, by_kind, climbing_success
from torchloco.eval.rollout import evaluate
from torchloco.eval.system import load_policy
from torchloco.sim.config import TERRAIN_KINDS
from torchloco.modules import make_models
from torchloco.checkpoint import CheckpointError
from torchrl.envs.utils import ExplorationType, set_exploration_type

SMALL = {"mu_hidden": [16], "delta_hidden": [8], "actor_hidden": [32], "critic_hidden": [32]}


def scripted_policy(lateral):
    """Row ``i`` pushes sideways with ``lateral[i]``: on the stand-in env it falls after a known number of steps."""
    a = torch.zeros(len(lateral), 12)
    a[:, 4:8] = torch.tensor(lateral)[:, None]
    return TensorDictModule(lambda proprio: a.clone(), in_keys=[keys.PROPRIO], out_keys=[keys.ACTION])


def test_evaluate_counts_exactly_each_envs_share():
    # lateral 0: never falls, truncated at 10 steps; 0.5: y += 0.15/step, falls at step 4; 1.0: falls at step 2
    env = PointEnv(num_envs=3, max_steps=10, seed=0)
    per, steps = evaluate(env, scripted_policy([0.0, 0.5, 1.0]), episodes=7, max_steps=10, dt=0.1)
    assert len(per["success"]) == 7
    assert sorted(per["env"].tolist()) == [0, 0, 0, 1, 1, 2, 2]  # shares 3, 2, 2; later episodes not counted
    assert steps == 30  # env 0's three full episodes; envs 1 and 2 kept stepping, uncounted
    length = {0: 10, 1: 4, 2: 2}
    for e, n, s, f, ttf in zip(
        per["env"].tolist(),
        per["episode_length"].tolist(),
        per["success"].tolist(),
        per["fell"].tolist(),
        per["time_to_fall"].tolist(),
    ):
        assert n == length[e]
        assert s == (e == 0) and f == (e != 0)
        assert ttf == pytest.approx(1.0 if e == 0 else length[e] / 10)
    assert per["terrain_kind"].eq(-1).all()  # the stand-in has no terrain kinds
    assert all(torch.isfinite(v.float()).all() for v in per.values())


def test_evaluate_more_envs_than_episodes():
    env = PointEnv(num_envs=4, max_steps=5, seed=0)
    per, steps = evaluate(env, scripted_policy([0.0] * 4), episodes=2, max_steps=5, dt=0.1)
    assert sorted(per["env"].tolist()) == [0, 1] and steps == 5


def test_evaluate_rejects_an_env_that_never_ends():
    env = PointEnv(num_envs=1, max_steps=50, seed=0)
    with pytest.raises(RuntimeError, match="ran past 10 steps"):
        evaluate(env, scripted_policy([0.0]), episodes=1, max_steps=10, dt=0.1)


def _checkpoint(tmp_path, models):
    return save_small_checkpoint(tmp_path / "ckpt.pt", models, SMALL)


def _obs(n=5):
    g = torch.Generator().manual_seed(0)
    return TensorDict(
        {
            keys.PROPRIO: torch.randn(n, 42, generator=g),
            keys.EXTRINSICS: torch.randn(n, 23, generator=g),
            keys.TERRAIN_NOW: torch.randn(n, 2, generator=g),
            keys.TERRAIN_AHEAD: torch.randn(n, 2, generator=g),
        },
        batch_size=[n],
    )


def test_standing_at_the_first_riser_is_no_climbing_success():
    # A blind policy that walks up to the first riser and stands there survives: success says 1.
    kind = {k: TERRAIN_KINDS.index(k) for k in ("flat", "stairs_up", "stairs_down")}
    per = {
        "terrain_kind": torch.tensor([kind["stairs_up"]] * 3 + [kind["stairs_down"], kind["flat"]]),
        "success": torch.tensor([1.0, 1.0, 0.0, 1.0, 1.0]),
        "height_change": torch.tensor([0.0, 0.4, 0.3, -0.8, 0.0]),
        "time_to_fall": torch.ones(5),
        "distance": torch.ones(5),
    }
    assert climbing_success(per).tolist() == [0.0, 1.0, 0.0, 1.0, 1.0]  # down-stairs and flat as before
    up = by_kind(per)["stairs_up"]
    assert up["success_rate"] == pytest.approx(2 / 3)
    assert up["climbed"] == pytest.approx(2 / 3) and up["climbing_success_rate"] == pytest.approx(1 / 3)
    assert "climbed" not in by_kind(per)["stairs_down"]
    per["height_change"][0] = CLIMB_MIN  # on the first tread of a 5 cm riser
    assert climbing_success(per)[0] == 1.0
    assert climbing_success({k: v for k, v in per.items() if k != "height_change"}) is None


def test_command_differences_name_what_the_policy_was_trained_under():
    from torchloco.envs.config import EnvConfig, commands_of

    trained = commands_of({"commands": {"stairs_wz": [-0.4, 0.4]}})
    policy = LoadedPolicy(torch.nn.Identity(), [], "checkpoint", "blind", 1, None, trained)
    assert command_differences(policy, EnvConfig(commands={"stairs_wz": (-0.4, 0.4)})) == {}
    assert command_differences(policy, EnvConfig()) == {"stairs_wz": ([-0.4, 0.4], [-0.2, 0.2])}
    assert command_differences(policy, EnvConfig(), fixed_command=True) == {}  # --command replaces it on purpose
    old = LoadedPolicy(torch.nn.Identity(), [], "checkpoint", "blind", 1, None, None)  # records none
    assert command_differences(old, EnvConfig()) == {}


def test_checkpoint_and_export_give_the_same_actions(tmp_path):
    torch.manual_seed(0)
    models = make_models(SMALL)
    ckpt = _checkpoint(tmp_path, models)
    export_policy(models.policy, tmp_path / "export" / "policy.pt")
    a = load_policy(ckpt)
    b = load_policy(tmp_path / "export" / "policy.pt")
    assert (a.kind, a.stage, a.frames) == ("checkpoint", "blind", 123)
    assert b.kind == "exported"
    assert a.inputs == b.inputs == [(keys.PROPRIO, 42), (keys.EXTRINSICS, 23), (keys.TERRAIN_NOW, 2)]
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        x = a.module(_obs())[keys.ACTION]
        y = b.module(_obs())[keys.ACTION]
    assert x.abs().sum() > 0
    torch.testing.assert_close(x, y)


def test_evaluation_adopts_the_policys_action_settings(tmp_path, capsys):
    trained = {"action_scale": 0.3, "action_clip": 1.0, "action_delay": 2}
    layout = export_policy(make_models(SMALL).policy, tmp_path / "policy.pt", actuation=trained)
    assert layout["actuation"] == trained
    policy = load_policy(tmp_path / "policy.pt")
    assert policy.actuation == trained
    node = with_policy_actuation({"num_envs": 4}, policy)  # the config's default is 0.45
    assert node == {"num_envs": 4, "action_scale": 0.3}
    assert "env.action_scale=0.3 (config: 0.45)" in capsys.readouterr().err
    assert eval_env_config(node, EvalConfig(), 4).action_scale == 0.3
    # a policy that records nothing runs under the config's settings, with a warning
    export_policy(make_models(SMALL).policy, tmp_path / "old.pt")
    with pytest.warns(UserWarning, match="records no actuation"):
        assert with_policy_actuation({"num_envs": 4}, load_policy(tmp_path / "old.pt")) == {"num_envs": 4}


def test_load_policy_clear_errors(tmp_path):
    with pytest.raises(CheckpointError, match="does not exist"):
        load_policy(tmp_path / "missing.pt")
    bad = tmp_path / "corrupt.pt"
    bad.write_bytes(b"definitely not a checkpoint")
    with pytest.raises(CheckpointError, match="corrupt.pt.*corrupted"):
        load_policy(bad)
    export_policy(make_models(SMALL).policy, tmp_path / "policy.pt")
    (tmp_path / "policy.json").unlink()
    with pytest.raises(CheckpointError, match="input layout"):
        load_policy(tmp_path / "policy.pt")
    # a truncated checkpoint (e.g. a copy that was cut short)
    ckpt = _checkpoint(tmp_path, make_models(SMALL))
    data = ckpt.read_bytes()
    ckpt.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="corrupted"):
        load_policy(ckpt)


def test_eval_config_errors_name_the_value():
    with pytest.raises(ValueError, match="unknown keys \\['episods'\\]"):
        eval_config({"episods": 3})
    with pytest.raises(ValueError, match="eval.episodes = 0"):
        EvalConfig(episodes=0)
    with pytest.raises(ValueError, match="eval.kinds"):
        EvalConfig(kinds=["stairs"])
    with pytest.raises(ValueError, match="eval.stair_height"):
        EvalConfig(stair_height=[0.17, 0.10])
    with pytest.raises(ValueError, match="eval.command"):
        EvalConfig(command=[0.5])
    with pytest.raises(ValueError, match="eval.terminations = 'paper'; expected one of \\['training', 'released'\\]"):
        EvalConfig(terminations="paper")


def test_eval_env_config_applies_the_restrictions():
    ev = EvalConfig(kinds=["stairs_up", "stairs_down"], stair_height=[0.10, 0.17], command=[0.45, 0.0])
    env = {
        "num_envs": 7,
        "episode_length": 50,
        "curriculum": {"enabled": True},
        "terrain": {"mix": {"flat": 0.1, "stairs_up": 0.3, "stairs_down": 0.6}, "step_height": [0.10, 0.23]},
    }
    c = eval_env_config(env, ev, num_envs=3)
    assert c.num_envs == 3 and c.episode_length == 50
    assert not c.curriculum.enabled
    assert c.terrain.mix == {"stairs_up": 1.0, "stairs_down": 1.0}
    assert c.terrain.step_height == (0.10, 0.17)
    assert c.commands.slow_prob == 0 and c.commands.vx == (0.45, 0.45) and c.commands.stairs_wz == (0.0, 0.0)
    rec = eval_env_config(env, ev, 1, camera={"width": 160, "height": 120}, record_kind="stairs_down")
    assert rec.terrain.mix == {"stairs_down": 1.0} and rec.camera.width == 160


def test_released_terminations_end_an_episode_only_where_the_released_evaluation_did():
    """On flat and fractal ground the training rules end an episode at |pitch| > 0.2 rad or a trunk under
    0.24 m; the released evaluation only at 0.8 rad and 0.10 m, and never for yaw on stairs."""
    from torchloco.envs.terminations import TerminationContext, Terminations

    env = {"num_envs": 4, "terminations": {"max_roll": 0.5}}
    trained = eval_env_config(env, EvalConfig(), 4).terminations
    released = eval_env_config(env, EvalConfig(terminations="released"), 4).terminations
    assert (trained.max_pitch_flat, trained.min_height_flat, trained.max_yaw_stairs) == (0.2, 0.24, 0.5)
    assert released.max_roll == 0.5  # what the protocol does not name stays as configured
    # worlds: flat pitched 0.3 rad; flat trunk at 0.2 m; stairs turned 0.7 rad away; flat pitched 0.9 rad
    ctx = TerminationContext(
        rpy=torch.tensor([[0.0, 0.3, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.7], [0.0, 0.9, 0.0]]),
        trunk_height=torch.tensor([0.3, 0.2, 0.3, 0.3]),
        on_stairs=torch.tensor([False, False, True, False]),
        exploded=torch.zeros(4, dtype=torch.bool),
        body_contact=None,
    )
    assert Terminations(trained, torch.device("cpu"))(ctx).ne(0).tolist() == [True, True, True, True]
    assert Terminations(released, torch.device("cpu"))(ctx).ne(0).tolist() == [False, False, False, True]


def _trace(steps=60, frames=True):
    t = np.arange(steps) * 0.01
    trunk = np.stack([0.4 * t, 0.02 * np.sin(t), 0.3 + 0.01 * np.sin(20 * t)], -1)
    offsets = np.array([[0.18, -0.13], [0.18, 0.13], [-0.18, -0.13], [-0.18, 0.13]])
    feet = np.concatenate([trunk[:, None, :2] + offsets[None], np.zeros((steps, 4, 1))], -1)
    contact = (np.arange(steps)[:, None] // 10 + np.arange(4)[None]) % 2 == 0
    px = np.linspace(-0.3, 3.0, 100)
    imgs = [np.full((120, 160), 20 * i % 255, np.uint8) for i in range(steps // 7)] if frames else []
    return Trace(
        trunk=trunk,
        feet=feet,
        contact=contact,
        vx=np.full(steps, 0.4),
        vx_cmd=np.full(steps, 0.45),
        dt=0.01,
        profile_x=px,
        profile_z=np.where(px > 1.0, 0.15, 0.0),
        height_map=np.zeros((30, 160)),
        map_extent=(-0.3, 3.0, -0.3, 0.3),
        frames=imgs,
        frame_steps=list(range(0, steps, 7))[: len(imgs)],
    )


def test_pictures_are_small_and_readable(tmp_path):
    tr = _trace()
    assert side_view(tr, 10).shape == (240, 480, 3) and top_view(tr).shape == (160, 480, 3)
    video = write_video(tr, tmp_path / "v.mp4", fps=15)
    strip = write_strip(tr, tmp_path / "s.png")
    assert 0 < video.stat().st_size < 2**20 and 0 < strip.stat().st_size < 2**20
    cap = cv2.VideoCapture(str(video))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == len(tr.frames)
    ok, frame = cap.read()
    assert ok and frame.shape == (240, 160 * 2 + 480, 3)
    img = cv2.imread(str(strip))
    assert img.shape[1] == 6 * 160 and img.shape[0] > 120
    # without camera frames: the side view alone, one picture per 1 / fps
    write_video(_trace(frames=False), tmp_path / "plots.mp4", fps=10)
    cap = cv2.VideoCapture(str(tmp_path / "plots.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == math.ceil(60 / 10)


def test_trace_checks_shapes():
    tr = _trace()
    with pytest.raises(ValueError, match="Trace.feet"):
        Trace(
            trunk=tr.trunk,
            feet=tr.feet[:, :3],
            contact=tr.contact,
            vx=tr.vx,
            vx_cmd=tr.vx_cmd,
            dt=0.01,
            profile_x=tr.profile_x,
            profile_z=tr.profile_z,
        )


def test_an_export_rebuilt_as_tensordict_modules_lands_on_the_requested_device():
    # The rebuild once mixed the export's tensors (on the requested device) with new CPU ones and failed
    # on CUDA; "meta" stands in for a second device on a CPU-only machine.
    from torchloco.eval.system import tensordict_policy

    loaded = tensordict_policy("pretrained:blind_stairs_g0", "meta")
    assert {p.device.type for p in loaded.module.parameters()} == {"meta"}
