"""Evaluation metrics on hand-built rollouts."""

import pytest
import torch
from tensordict import TensorDict

from torchloco import keys
from torchloco.eval import metrics


def rollout(lengths_falls, t=10):
    """Rows whose first episode ends at the given step, by a fall (True) or truncation (False);
    ``None`` = the episode runs past the rollout."""
    b = len(lengths_falls)
    done = torch.zeros(b, t, 1, dtype=torch.bool)
    term = torch.zeros(b, t, 1, dtype=torch.bool)
    for i, spec in enumerate(lengths_falls):
        if spec is None:
            continue
        length, falls = spec
        done[i, length - 1] = True
        term[i, length - 1] = falls
        if length + 2 < t:  # a second episode that must be ignored
            done[i, length + 2] = term[i, length + 2] = True
    odo = torch.arange(1, t + 1, dtype=torch.float32).mul(0.1).expand(b, t).unsqueeze(-1).clone()  # 0.1 m per step
    vel = torch.zeros(b, t, 3)
    vel[..., 0] = 0.4
    cmd = torch.zeros(b, t, 4)
    cmd[..., 0] = 0.5
    tau = torch.zeros(b, t, 12)
    tau[:, 1::2] = 1.0  # alternates 0, 1, 0, 1 on every joint
    proprio = torch.zeros(b, t, 42)
    proprio[..., metrics.QD_SLICE] = 2.0  # qd = 2 rad/s
    return TensorDict(
        {
            keys.COMMAND: cmd,
            "next": {
                keys.DONE: done,
                keys.TERMINATED: term,
                keys.ODOMETRY: odo,
                keys.BASE_LIN_VEL: vel,
                keys.JOINT_TORQUE: tau,
                keys.PROPRIO: proprio,
            },
        },
        [b, t],
    )


def test_episode_extent_and_falls():
    td = rollout([(4, True), (10, False), None, (6, False)])
    assert metrics.episode_length(td).tolist() == [4, 10, 10, 6]
    assert metrics.fell(td).tolist() == [True, False, False, False]
    assert metrics.fall_step(td).tolist() == [4, -1, -1, -1]


def test_success_and_time_to_fall():
    td = rollout([(4, True), (10, False), None, (6, False), (10, True)])
    assert metrics.success(td, max_steps=10).tolist() == [False, True, True, False, True]
    ttf = metrics.time_to_fall(td, max_steps=10)
    torch.testing.assert_close(ttf, torch.tensor([0.4, 1.0, 1.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match="need 99"):
        metrics.success(td, max_steps=100)


def test_distance_tracking_smoothness_energy():
    td = rollout([(4, True), None])
    torch.testing.assert_close(metrics.distance(td), torch.tensor([0.4, 1.0]))
    torch.testing.assert_close(metrics.velocity_tracking_error(td), torch.tensor([0.1, 0.1]))
    # |delta tau| = 1 on each of 12 joints at every step -> 12 (sum) or 1 (mean)
    torch.testing.assert_close(metrics.smoothness(td), torch.tensor([12.0, 12.0]))
    torch.testing.assert_close(metrics.smoothness(td, "mean"), torch.tensor([1.0, 1.0]))
    # work: |tau * qd| summed over joints = 24 W on odd steps, 0 on even ones, dt = 0.01 s
    torch.testing.assert_close(metrics.energy(td, dt=0.01), torch.tensor([2 * 24 * 0.01, 5 * 24 * 0.01]))


def test_yaw_rate_error_sees_a_robot_walking_a_circle():
    td = rollout([(4, True), None])
    wz = torch.zeros(2, 10, 3)
    wz[..., 2] = 0.1  # turning left at 0.1 rad/s under a straight-ahead command
    wz[0, 4:, 2] = 5.0  # after the first episode: ignored
    td.set(("next", *keys.BASE_ANG_VEL), wz)
    torch.testing.assert_close(metrics.velocity_tracking_error(td), torch.tensor([0.1, 0.1]))
    torch.testing.assert_close(metrics.yaw_rate_error(td), torch.tensor([0.1, 0.1]))
    td[keys.COMMAND][..., 2] = 0.1
    torch.testing.assert_close(metrics.yaw_rate_error(td), torch.tensor([0.0, 0.0]))


def test_height_change_counts_only_the_first_episode():
    td = rollout([(4, True), None])
    h = torch.arange(10, dtype=torch.float32).mul(0.05).expand(2, 10).unsqueeze(-1).clone()  # 5 cm a step up
    td.set(("next", *keys.TERRAIN_HEIGHT), h)
    # row 0's first episode ends at step 4 (index 3): 0.15 m up; row 1 runs the whole rollout: 0.45 m
    torch.testing.assert_close(metrics.height_change(td), torch.tensor([0.15, 0.45]))


def test_termination_cause_of_the_first_episode_only():
    td = rollout([(4, True), (10, False), (3, True)])
    yaw, body = (1 << keys.TERMINATION_CAUSES.index(n) for n in ("yaw", "body_contact"))
    cause = torch.zeros(3, 10, 1, dtype=torch.long)
    cause[0, 3] = yaw
    cause[2, 2] = yaw | body
    cause[1, 5] = body  # row 1 was truncated, not terminated: no cause
    cause[2, 5] = body  # row 2's second episode: ignored
    td.set(("next", *keys.TERMINATION_CAUSE), cause)
    assert metrics.termination_cause(td).tolist() == [yaw, 0, yaw | body]
    shares = metrics.cause_shares(metrics.termination_cause(td))
    assert shares["yaw"] == pytest.approx(2 / 3) and shares["body_contact"] == pytest.approx(1 / 3)
    assert shares["roll"] == 0.0


def test_summary_and_errors():
    td = rollout([(4, True), None])
    s = metrics.summarize(td, max_steps=10, dt=0.01)
    assert s["success_rate"] == 0.5 and s["fall_rate"] == 0.5 and s["episodes"] == 2
    assert s["time_to_fall"] == pytest.approx(0.7)
    with pytest.raises(ValueError, match=r"\[B, T\]"):
        metrics.episode_mask(td[0])
    with pytest.raises(ValueError, match="joint_reduction"):
        metrics.smoothness(td, "max")
