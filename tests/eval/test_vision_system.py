"""The vision system (lookahead policy + g_0 + g_i) on the real env: composed from a file, evaluated with
the camera on into the same JSON as any policy, reset-safe in batched rollouts with a partial reset, and
bad compositions named (no lookahead input, no g_0, another image size or frame spacing than the camera's)."""

import json

import pytest
import torch

from helpers.deployed import lookahead_teacher, train_g0, vision_checkpoint
from torchloco import keys as K
from torchloco.eval.system import load_policy
from torchloco.eval.run import run as evaluate
from torchloco.eval.system import compose, vision_producer, with_policy_camera, write_system

H, W = 24, 32
ENV = {"num_envs": 4, "episode_length": 60, "terrain": {"mix": {"flat": 1.0}}, "randomization": {"enabled": False}}


@pytest.fixture(scope="module")
def parts(tmp_path_factory):
    d = tmp_path_factory.mktemp("system")
    teacher = lookahead_teacher(d / "lookahead.pt")
    g0 = train_g0(d / "adaptation", teacher=str(teacher), iterations=1)
    vision = vision_checkpoint(d / "vision_best.pt", H, W, mean=0.5, std=2.0)
    system = write_system(
        d / "system.json", "adaptation/checkpoints/" + g0["checkpoint"].split("/")[-1], "vision_best.pt"
    )
    return {"dir": d, "teacher": teacher, "policy": g0["checkpoint"], "vision": vision, "system": system}


def test_a_system_file_loads_as_a_policy_that_reads_no_privileged_input(parts):
    loaded = load_policy(parts["system"])
    assert loaded.kind == "vision_system" and loaded.stage == "adaptation" and not loaded.privileged_inputs
    assert [k for k, _ in loaded.inputs] == [
        K.PROPRIO,
        K.PROPRIO_HISTORY,
        K.CAMERA_GRAY,
        K.CAMERA_IS_NEW,
        K.ROLL_PITCH,
        K.COMMAND,
        K.EPISODE_ID,
    ]
    assert loaded.camera["width"] == W and loaded.camera["height"] == H and loaded.camera["rate"] == 15.0
    assert with_policy_camera({}, loaded)["camera"] == {"width": W, "height": H}
    producer = vision_producer(loaded.module)
    assert producer is not None and producer.frame_spacing == 4


def test_evaluate_runs_the_system_with_the_camera_on_into_the_same_json(parts, tmp_path):
    base = {"seed": 0, "device": "cpu", "env": dict(ENV)}
    plain = evaluate({**base, "eval": {"checkpoint": parts["policy"], "episodes": 4}})
    seen = evaluate(
        {**base, "eval": {"checkpoint": str(parts["system"]), "episodes": 4, "output": str(tmp_path / "eval.json")}}
    )
    assert plain["privileged_inputs"] is True and seen["privileged_inputs"] is False
    assert set(plain) - set(seen) == set() and set(seen) - set(plain) == {"camera"}
    assert seen["episodes"] == 4 and 0 <= seen["success_rate"] <= 1
    assert json.loads((tmp_path / "eval.json").read_text())["camera"]["width"] == W


def test_the_system_is_reset_safe_in_a_batched_env_with_a_partial_reset(parts):
    """Three robots, robot 1 reset alone mid-way: each robot's gamma_ahead equals that of a system that saw
    only its rows, and robot 1's stack restarted with its new episode."""
    from torchloco.envs import EnvConfig, LocomotionEnv

    loaded = load_policy(parts["system"])
    node = with_policy_camera({**ENV, "num_envs": 3, "proprio_history": 50}, loaded)
    env = LocomotionEnv(EnvConfig.from_mapping(node))
    solo = [load_policy(parts["system"]).module for _ in range(3)]
    try:
        td = env.reset()
        with torch.no_grad():
            for t in range(50):
                if t == 25:
                    td = env.reset(td.set(K.RESET, torch.tensor([[False], [True], [False]]))).exclude(K.RESET)
                td = loaded.module(td)
                for r in range(3):
                    one = solo[r](
                        td[r : r + 1]
                        .clone()
                        .exclude(K.LATENT, K.ACTION, K.LOC, K.SCALE, K.SAMPLE_LOG_PROB, K.CMS_PREDICTION)
                    )
                    assert torch.allclose(
                        one.get(K.LATENT_GAMMA_AHEAD), td.get(K.LATENT_GAMMA_AHEAD)[r : r + 1], atol=1e-5
                    ), (t, r)
                td = env.step(td)
                td = td.get(K.NEXT)
        count = vision_producer(loaded.module)._state["count"]
        assert int(count[1]) < int(count[0]) == int(count[2])
    finally:
        env.close()


def test_bad_compositions_are_named(parts, tmp_path):
    with pytest.raises(
        ValueError, match=r"has no lookahead input: its head reads \['proprio', 'latent/z', 'latent/gamma_t'\]"
    ):
        compose("pretrained:blind_stairs", parts["vision"])
    with pytest.raises(ValueError, match="has no adaptation module g_0"):
        compose(parts["teacher"], parts["vision"])
    with pytest.raises(ValueError, match="predicts \\['z_0'.*'gamma_ahead'"):
        compose(parts["policy"], vision_checkpoint(tmp_path / "z.pt", H, W, targets=("z",)))
    loaded = compose(parts["policy"], parts["vision"])
    with pytest.raises(ValueError, match=r"reads 24 x 32 frames \(height x width\); the camera renders 60 x 80"):
        with_policy_camera({"camera": {"width": 80, "height": 60}}, loaded)
    with pytest.raises(ValueError, match=r"stacks frames 4 apart at 15 Hz \(0.267 s\); the camera runs at 30 Hz"):
        with_policy_camera({"camera_rate": 30.0}, loaded)
    spaced = compose(parts["policy"], vision_checkpoint(tmp_path / "s.pt", H, W, frame_spacing=2, camera_rate=7.5))
    with pytest.raises(ValueError, match=r"stacks frames 2 apart at 7.5 Hz \(0.267 s\); the camera runs at 15 Hz"):
        with_policy_camera({}, spaced)
    with pytest.warns(UserWarning, match="records no camera rate"):
        compose(parts["policy"], vision_checkpoint(tmp_path / "n.pt", H, W, camera_rate=None))
    from torchloco.checkpoint import CheckpointError

    with pytest.raises(CheckpointError, match="vision module .*does not exist"):
        compose(parts["policy"], tmp_path / "missing.pt")
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "torchloco.vision_system", "version": 1, "policy": str(parts["policy"])}))
    with pytest.raises(CheckpointError, match=r"lacks \['vision'\]"):
        load_policy(bad)


def test_collecting_with_the_system_logs_g_i_beside_g_0(parts, tmp_path):
    from torchloco.data import find_runs, read_run
    from torchloco.trainers.collect import run as collect

    summary = collect(
        {
            "seed": 0,
            "device": "cpu",
            "env": dict(ENV),
            "collect": {
                "policy": str(parts["system"]),
                "out_dir": str(tmp_path),
                "seconds": 0.3,
                "name_prefix": "v_",
                "num_workers": 1,
            },
        }
    )
    assert summary["policy_kind"] == "vision_system" and summary["latent_source"] == "g_0"
    assert summary["camera"]["width"] == W and summary["privileged_inputs"] == []
    log = read_run(find_runs(tmp_path)[0])
    gamma = log.steps.get(K.LATENT_GAMMA_AHEAD)
    # g_i's output, in latent units, beside g_0's latents; no privileged gamma_ahead
    assert gamma.shape == (30, 1) and log.meta["vision"].endswith("vision_best.pt")
    assert K.PRIV_LOG_GAMMA_AHEAD not in set(log.steps.keys(True, True))
