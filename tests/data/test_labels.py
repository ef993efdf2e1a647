"""The time-shift label rule on constructed trajectories."""

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from torchloco import keys as K
from torchloco.data import LabelConfig, RolloutLog, SampleConfig, label_indices, make_samples, savgol_filter
from torchloco.data.savgol import savgol_coeffs


def constructed_log(v, episode=None, hz=100.0, with_velocity=True, cmd_vx=None, name="constructed"):
    """A log whose forward velocity is ``v`` [m/s] per step; gamma_t = step index (so labels name their step)."""
    v = np.asarray(v, dtype=np.float32)
    n = v.size
    episode = np.zeros(n, np.int64) if episode is None else np.asarray(episode, np.int64)
    t = np.arange(n) / hz
    cmd = np.zeros((n, 4), np.float32)
    cmd[:, 0] = v if cmd_vx is None else cmd_vx
    steps = {
        K.RUN_TIME: torch.from_numpy(t),
        K.EPISODE_ID: torch.from_numpy(episode),
        K.CAMERA_COUNTER: torch.arange(n, dtype=torch.int64),  # a frame at every step
        K.ROLL_PITCH: torch.zeros(n, 2),
        K.COMMAND: torch.from_numpy(cmd),
        K.LATENT_Z: torch.zeros(n, 8),
        K.LATENT_GAMMA_NOW: torch.arange(n, dtype=torch.float32)[:, None],
    }
    if with_velocity:
        vel = np.zeros((n, 3), np.float32)
        vel[:, 0] = v
        steps[K.BASE_LIN_VEL] = torch.from_numpy(vel)
    frames = TensorDict(
        {
            K.RUN_TIME: torch.from_numpy(t),
            K.CAMERA_COUNTER: torch.arange(n),
            K.CAMERA_GRAY: torch.zeros(n, 4, 4, dtype=torch.uint8),
        },
        batch_size=[n],
    )
    return RolloutLog(TensorDict(steps, batch_size=[n]), frames, name=name)


def test_constant_speed_shift_is_distance_over_speed():
    log = constructed_log(np.full(400, 0.5))
    j, info = label_indices(log, LabelConfig(mode="distance", distance=0.15))
    assert info["mode"] == "distance" and info["source"] == "base_lin_vel"
    shift = round(0.15 / 0.5 * 100)  # 30 steps
    valid = j >= 0
    assert torch.equal(j[valid] - torch.nonzero(valid)[:, 0], torch.full((int(valid.sum()),), shift))
    assert int(valid.sum()) == 400 - shift  # the last 30 steps have no label


def test_stop_and_go_gives_no_label_while_standing_until_episode_end():
    v = np.concatenate([np.full(100, 0.5), np.zeros(100), np.full(100, 0.5), np.zeros(100)])
    log = constructed_log(v)
    j, _ = label_indices(log, LabelConfig(distance=0.15))
    # walking, then standing: the label waits for the robot to move again (step 200 onwards)
    assert int(j[90]) == 200 + (30 - 10)  # 10 steps (5 cm) before the stop, 20 more after
    assert int(j[150]) == 230  # standing: the next 15 cm are walked from step 200
    assert int(j[270]) == 300 and int(j[269]) == 299  # the last 15 cm walked end at step 300
    assert (j[271:] == -1).all()  # standing still until the episode ends: no label, not padded


def test_no_label_crosses_an_episode_boundary():
    episode = np.repeat([0, 1], 200)
    log = constructed_log(np.full(400, 0.5), episode=episode)
    for cfg in (LabelConfig(mode="distance"), LabelConfig(mode="time", shift=0.8)):
        j, _ = label_indices(log, cfg)
        ok = j >= 0
        src = torch.nonzero(ok)[:, 0]
        assert torch.equal(torch.from_numpy(episode)[src], torch.from_numpy(episode)[j[ok]])
        assert (j[200 - 1] == -1) and (j[400 - 1] == -1)


def test_time_mode_is_the_fixed_shift():
    log = constructed_log(np.full(300, 0.3))
    j, info = label_indices(log, LabelConfig(mode="time", shift=0.8))
    assert info["mode"] == "time"
    valid = j >= 0
    assert int(valid.sum()) == 300 - 80
    assert torch.equal(j[valid], torch.nonzero(valid)[:, 0] + 80)


def test_without_velocity_falls_back_to_time_or_uses_the_command(caplog):
    log = constructed_log(np.full(300, 0.5), with_velocity=False)
    with caplog.at_level("WARNING"):
        j, info = label_indices(log, LabelConfig(mode="distance", shift=0.8))
    assert info["mode"] == "time" and "time mode" in caplog.text
    assert int(j[0]) == 80
    j, info = label_indices(log, LabelConfig(mode="distance", velocity_source="command"))
    assert info == {**info, "mode": "distance", "source": "command"} and int(j[0]) == 30
    with pytest.raises(ValueError, match="base_lin_vel"):
        label_indices(log, LabelConfig(velocity_source="base_lin_vel"))


def test_samples_carry_the_shifted_estimate_and_drop_invalid():
    log = constructed_log(np.full(300, 0.5))
    cfg = SampleConfig(
        height=4, width=4, frame_spacing=2, history=20, targets=("gamma_t", "gamma_ahead"), smooth_window=1
    )
    td, info = make_samples(log, cfg)
    # first valid frame needs 19 history steps, last valid needs 30 steps of lookahead
    assert info["samples"] == 300 - 19 - 30 == td.batch_size[0]
    now = td[K.CMS_LABEL][:, 0]
    assert torch.equal(td[K.CMS_LABEL][:, 1], now + 30)
    assert td[K.FRAMES].shape == (info["samples"], 3, 4, 4) and td[K.IMU_HISTORY].shape == (info["samples"], 20, 6)


def test_bad_label_settings_are_named():
    with pytest.raises(ValueError, match="'speed'"):
        LabelConfig(mode="speed")
    with pytest.raises(ValueError, match="-0.1"):
        LabelConfig(distance=-0.1)
    with pytest.raises(ValueError, match="'theta'"):
        SampleConfig(targets=("theta",))


def test_savgol_matches_polynomials_and_textbook_weights():
    assert np.allclose(savgol_coeffs(5, 2) * 35, [-3, 12, 17, 12, -3])
    t = np.arange(120.0)
    cubic = 1e-3 * t**3 - 0.1 * t**2 + t
    assert np.allclose(savgol_filter(cubic, 41, 3), cubic, atol=1e-6)  # order-3 fits keep cubics, edges too
    noisy = np.sin(t / 10) + np.random.default_rng(0).normal(0, 0.1, t.size)
    assert np.std(savgol_filter(noisy, 41, 3) - np.sin(t / 10)) < 0.06
    with pytest.raises(ValueError, match="odd"):
        savgol_filter(noisy, 40, 3)
