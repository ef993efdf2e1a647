"""The online vision producer: it feeds g_i exactly the samples the CMS trainer trains on, restarts a
robot's stack and history with its episode, never mixes robots, and names a camera it was not trained on."""

import pytest
import torch
from tensordict import TensorDict

from torchloco import keys as K
from torchloco.data import SampleConfig, make_samples
from torchloco.data.synthetic import make_synthetic_log
from torchloco.modules.vision import make_vision_predictor
from torchloco.modules.vision_producer import VisionProducer

H, W = 24, 32


def predictor(targets=("z_0", "z_1", "gamma_ahead"), seed=0):
    torch.manual_seed(seed)
    p = make_vision_predictor("0.5", H, W, 50, target_names=list(targets)).eval()
    p.set_target_stats(torch.tensor([0.0, 1.0, 2.0]), torch.tensor([1.0, 2.0, 3.0]))
    return p


def step_inputs(log):
    """The log replayed as the env hands it out: per step the latest frame, is_new when it arrives."""
    s = log.steps
    counter = s.get(K.CAMERA_COUNTER)
    pix = log.frames.get(K.CAMERA_GRAY)
    by_counter = {int(c): i for i, c in enumerate(log.frames.get(K.CAMERA_COUNTER))}
    rows = []
    for i in range(len(log)):
        c = int(counter[i])
        new = c >= 0 and (i == 0 or c != int(counter[i - 1]))
        rows.append(
            {
                K.CAMERA_GRAY: pix[by_counter[c]] if c >= 0 else torch.zeros(H, W, dtype=torch.uint8),
                K.CAMERA_IS_NEW: torch.tensor([new]),
                K.ROLL_PITCH: s.get(K.ROLL_PITCH)[i],
                K.COMMAND: s.get(K.COMMAND)[i],
                K.EPISODE_ID: s.get(K.EPISODE_ID)[i].reshape(1),
            }
        )
    return rows


def batch(rows):
    return TensorDict({k: torch.stack([r[k] for r in rows]) for k in rows[0]}, batch_size=[len(rows)])


def test_the_stack_and_history_are_what_the_cms_samples_hold():
    """Replayed step by step, the producer runs g_i on the very FRAMES and IMU_HISTORY that make_samples
    cuts from the log (current, -4, -8 frames; 50 readings ending at the frame's step) -- SYNTHETIC TEST DATA."""
    log = make_synthetic_log("s", seed=3, n_episodes=2, episode_s=4.0, height=H, width=W)
    samples, _ = make_samples(log, SampleConfig(height=H, width=W, targets=("gamma_ahead",)))
    assert samples.batch_size[0] > 10
    want = {float(t): i for i, t in enumerate(samples.get(K.CMS_TIME))}
    p = predictor()
    seen = []
    p.register_forward_hook(lambda m, args, out: seen.append((args[0].clone(), args[1].clone())))
    prod = VisionProducer(p, frame_spacing=4, camera_rate=15.0)
    times = log.steps.get(K.RUN_TIME)
    matched = 0
    for i, row in enumerate(step_inputs(log)):
        n = len(seen)
        prod(batch([row]))
        if len(seen) > n and float(times[i]) in want:
            j = want[float(times[i])]
            frames, imu = seen[-1]
            assert torch.equal(frames[0], samples.get(K.FRAMES)[j]), f"stack at step {i}"
            assert torch.allclose(imu[0], samples.get(K.IMU_HISTORY)[j]), f"history at step {i}"
            matched += 1
    assert matched == samples.batch_size[0]


def test_output_is_the_denormalised_gamma_ahead_held_between_frames():
    p = predictor()
    prod = VisionProducer(p, frame_spacing=2)
    rows = step_inputs(make_synthetic_log("s", seed=1, n_episodes=1, episode_s=1.0, height=H, width=W))
    outs = []
    for row in rows:
        td = prod(batch([row]))
        outs.append(
            (td.get(K.LATENT_GAMMA_AHEAD)[0, 0].item(), td.get(K.CMS_PREDICTION)[0].clone(), bool(row[K.CAMERA_IS_NEW]))
        )
    # before the first frame: the target mean (z-score 0); then std * prediction + mean of the gamma_ahead column
    first = next(i for i, o in enumerate(outs) if o[2])
    assert all(o[0] == 2.0 for o in outs[:first])
    for g, pred, _ in outs[first:]:
        assert g == pytest.approx(float(pred[2]) * 3.0 + 2.0, abs=1e-5)
    # held: the output only changes on steps with a new frame
    changes = [i for i in range(1, len(outs)) if outs[i][0] != outs[i - 1][0]]
    assert changes and all(outs[i][2] for i in changes)


def test_a_reset_restarts_one_robot_and_never_touches_the_others():
    """Three robots in one batch, robot 1 reset mid-way (a new episode id): every robot's outputs equal
    those of a producer that saw only that robot, and robot 1 after its reset equals a fresh producer."""
    logs = [make_synthetic_log(f"r{r}", seed=20 + r, n_episodes=1, episode_s=2.0, height=H, width=W) for r in range(3)]
    streams = [step_inputs(log) for log in logs]
    n = min(len(s) for s in streams)
    cut = 90
    for row in streams[1][cut:]:  # robot 1 starts a new episode at step `cut`
        row[K.EPISODE_ID] = torch.tensor([7])
    p = predictor()
    together = VisionProducer(p)
    alone = [VisionProducer(p) for _ in range(3)]
    fresh = VisionProducer(p)
    for t in range(n):
        out = together(batch([s[t] for s in streams])).get(K.CMS_PREDICTION)
        for r in range(3):
            solo = alone[r](batch([streams[r][t]])).get(K.CMS_PREDICTION)[0]
            assert torch.allclose(out[r], solo, atol=1e-5), f"robot {r} at step {t}"
        if t >= cut:
            assert torch.allclose(out[1], fresh(batch([streams[1][t]])).get(K.CMS_PREDICTION)[0], atol=1e-5)
    # the reset robot's stack holds copies of its first new frame until three frames have arrived
    st = together._state
    assert int(st["count"][1]) < int(st["count"][0])


def test_reset_without_episode_ids_and_leading_batch_dims():
    p = predictor()
    rows = step_inputs(make_synthetic_log("s", seed=2, n_episodes=1, episode_s=1.0, height=H, width=W))
    for r in rows:
        r.pop(K.EPISODE_ID)
    prod, fresh = VisionProducer(p), VisionProducer(p)
    for row in rows[:40]:
        prod(batch([row]))
    prod.reset()
    for row in rows[40:]:
        a = prod(batch([row])).get(K.CMS_PREDICTION)
        assert torch.equal(a, fresh(batch([row])).get(K.CMS_PREDICTION))
    # one robot without a batch dimension, as a runtime may hand it over
    single = VisionProducer(p)(TensorDict(rows[0], batch_size=[]))
    assert single.get(K.LATENT_GAMMA_AHEAD).shape == (1,)
    # a [2, 2] batch (ParallelEnv's [workers, robots]) is four robots
    two = VisionProducer(p)
    td = batch([rows[0]] * 4).reshape(2, 2)
    assert two(td).get(K.LATENT_GAMMA_AHEAD).shape == (2, 2, 1)


def test_bad_inputs_are_named():
    with pytest.raises(ValueError, match="gamma_ahead"):
        VisionProducer(make_vision_predictor("0.5", H, W, 50, target_names=["z_0"]))
    prod = VisionProducer(predictor(), frame_spacing=4, camera_rate=15.0, source="vision checkpoint 'v.pt'")
    with pytest.raises(ValueError, match=r"'v.pt' reads 24 x 32 frames .* renders 60 x 80.*env.camera.height=24"):
        prod.check_camera(80, 60, 15.0)
    with pytest.raises(ValueError, match=r"4 apart at 15 Hz \(0.267 s\).*30 Hz.*0.133 s.*env.camera_rate=15"):
        prod.check_camera(32, 24, 30.0)
    prod.check_camera(32, 24, 15.0)
    row = step_inputs(make_synthetic_log("s", seed=2, n_episodes=1, episode_s=0.5, height=H + 2, width=W))[0]
    with pytest.raises(ValueError, match=r"reads 24 x 32 frames .* gave \(26, 32\)"):
        prod(batch([row]))
    with pytest.raises(KeyError, match="camera/gray.*env.camera"):
        prod(TensorDict({K.ROLL_PITCH: torch.zeros(1, 2)}, [1]))
