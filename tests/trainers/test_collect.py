"""The collect stage on the real env (4 robots, a 32 x 24 camera, 2 s): logs round-trip through the readers
and the CMS buffer, their labels come from g_0's latent column (never the privileged terrain beside it), an
export is rebuilt to log the same latents, and privileged policies, a missing camera and an empty
collection are refused with the values named."""

import json

import pytest
import torch

from helpers.deployed import train_g0
from torchloco import keys as K
from torchloco.data import CMSBuffer, LabelConfig, SampleConfig, find_runs, label_indices, make_samples, read_run
from torchloco.data.authors import read_authors
from torchloco.trainers.collect import run

CAMERA = {"width": 32, "height": 24}
ENV = {
    "num_envs": 4,
    "episode_length": 150,
    "terrain": {"mix": {"stairs_up": 1.0}, "step_height": [0.10, 0.12], "first_step": 0.4},
    "camera": CAMERA,
    "camera_rate": 15.0,
    "randomization": {"enabled": False},
}
SAMPLES = SampleConfig(
    height=24,
    width=32,
    targets=("z", "gamma_t", "gamma_ahead"),
    smooth_window=1,
    labels=LabelConfig(mode="time", shift=0.3),
)


def cfg(out, policy, env=None, **collect):
    return {
        "stage": "collect",
        "seed": 0,
        "device": "cpu",
        "env": {**ENV, **(env or {})},
        "collect": {
            "policy": str(policy),
            "out_dir": str(out),
            "seconds": 2.0,
            "name_prefix": "t_",
            "num_workers": 1,
            **collect,
        },
    }


@pytest.fixture(scope="module")
def g0_run(tmp_path_factory):
    """A blind policy (pretrained:blind_stairs) behind a g_0 trained for two DAgger iterations."""
    return train_g0(tmp_path_factory.mktemp("g0"))


@pytest.fixture(scope="module")
def collected(g0_run, tmp_path_factory):
    out = tmp_path_factory.mktemp("logs")
    return out, run(cfg(out, g0_run["checkpoint"], authors=True))


def test_collection_writes_one_log_per_robot_episode(collected):
    out, summary = collected
    # 200 control steps of 4 robots with 150-step episodes: 4 ended, 4 cut by the stop
    assert summary["latent_source"] == "g_0" and summary["privileged_inputs"] == []
    assert summary["episodes_ended"] == 4 and summary["runs"] == 8 and summary["partial"] == 4
    assert summary["robot_seconds"] == pytest.approx(4 * 200 * 0.01) and summary["rate"] > 0
    runs = [r for r in find_runs(out) if r.name != "authors"]
    assert len(runs) == 8 and all(r.name.startswith("t_ep") for r in runs)
    for r in runs:
        log = read_run(r)
        ended = log.meta["ended"]
        assert ended in ("truncated", "terminated", "collection_stopped")
        assert log.meta["camera_rate"] == 15.0 and log.meta["latent_source"] == "g_0"
        assert torch.unique(log.steps.get(K.EPISODE_ID)).numel() == 1
        n = len(log)
        if ended == "truncated":
            assert n == 150
        # frames at 15 Hz of a 100 Hz control loop, counted from 0, each timed at the step it arrived
        assert abs(log.frames.batch_size[0] - n * 0.01 * 15) <= 2
        assert tuple(log.frames.get(K.CAMERA_GRAY).shape[1:]) == (24, 32)
        counter = log.steps.get(K.CAMERA_COUNTER)
        first_rows = torch.searchsorted(counter, log.frames.get(K.CAMERA_COUNTER))
        assert torch.equal(log.steps.get(K.RUN_TIME)[first_rows], log.frames.get(K.RUN_TIME))
        # the privileged terrain sits beside, in its own group
        have = set(log.steps.keys(True, True))
        assert K.PRIV_LOG_TERRAIN_NOW in have and not any(k[0] == K.PRIV for k in have if isinstance(k, tuple))


def test_logs_round_trip_through_the_authors_format_and_the_cms_buffer(collected, tmp_path):
    out, _ = collected
    runs = sorted(r for r in find_runs(out) if r.name != "authors")
    native = read_run(runs[0])
    authors = read_authors(out / "authors" / runs[0].name)
    assert len(authors) == len(native) and authors.frames.batch_size == native.frames.batch_size
    assert torch.allclose(authors.steps.get(K.LATENT_GAMMA_NOW), native.steps.get(K.LATENT_GAMMA_NOW))
    buf = CMSBuffer(10_000, SAMPLES, scratch_dir=tmp_path / "scratch")
    for r in runs:
        buf.add_run(read_run(r))
    assert len(buf) >= 20
    buf.dumps(tmp_path / "dump")
    again = CMSBuffer.loads(tmp_path / "dump", scratch_dir=tmp_path / "scratch2")
    idx = again.indices()
    assert torch.equal(again.get(idx).get(K.CMS_LABEL), buf.get(idx).get(K.CMS_LABEL))
    assert torch.equal(again.get(idx).get(K.FRAMES), buf.get(idx).get(K.FRAMES))
    assert {r["camera_rate"] for r in again.runs} == {15.0}


def test_labels_come_from_g0s_latent_column_never_the_privileged_terrain(g0_run, collected):
    from torchloco.eval.system import load_policy
    from torchloco.eval.system import adaptation_module

    out, _ = collected
    g0 = adaptation_module(load_policy(g0_run["checkpoint"]).module)
    logs = [read_run(r) for r in sorted(find_runs(out)) if r.name != "authors"]
    # on stairs the privileged terrain is not what g_0 estimates: a leak would show
    log = max(logs, key=lambda lg: float(lg.steps.get(K.PRIV_LOG_TERRAIN_AHEAD).abs().sum()))
    assert log.steps.get(K.PRIV_LOG_TERRAIN_AHEAD).abs().max() > 0.05
    s = log.steps
    # the logged latents are g_0's outputs on the history of the logged proprio (the env restarts the
    # history with copies of the episode's first observation)
    proprio = s.get(K.PROPRIO)
    hist = torch.cat([proprio[:1].expand(49, -1), proprio])
    hist = torch.stack([hist[i : i + 50] for i in range(len(log))])
    with torch.no_grad():
        z, gamma = g0.module(hist)
    assert torch.allclose(s.get(K.LATENT_Z), z, atol=1e-5)
    assert torch.allclose(s.get(K.LATENT_GAMMA_NOW), gamma, atol=1e-5)
    samples, info = make_samples(log, SAMPLES)
    assert info["labels"]["mode"] == "time" and samples.batch_size[0] > 0
    j, _ = label_indices(log, SAMPLES.labels)
    steps_of = torch.searchsorted(s.get(K.RUN_TIME), samples.get(K.CMS_TIME))
    label = samples.get(K.CMS_LABEL)
    assert torch.equal(label[:, 9], s.get(K.LATENT_GAMMA_NOW)[j[steps_of], 0])  # shifted gamma_t of g_0
    assert torch.equal(label[:, :8], s.get(K.LATENT_Z)[steps_of])
    # scrambling every privileged column leaves the labels bit-identical
    scrambled = log.steps.clone()
    gen = torch.Generator().manual_seed(0)
    for k in scrambled.get(K.PRIV_LOG).keys(True, True):
        v = scrambled.get((K.PRIV_LOG, *((k,) if isinstance(k, str) else k)))
        v.copy_(torch.randn(v.shape, generator=gen) * 10)
    again, _ = make_samples(type(log)(scrambled, log.frames, log.name, log.frame_kind, log.meta), SAMPLES)
    assert torch.equal(again.get(K.CMS_LABEL), label)


def test_an_export_is_rebuilt_and_logs_the_same_latents(g0_run, collected, tmp_path):
    out, _ = collected
    summary = run(cfg(tmp_path, g0_run["export"], seconds=0.3))
    assert summary["policy_kind"] == "exported" and summary["latent_source"] == "g_0"
    a = read_run(tmp_path / "t_ep000004")
    b = read_run(out / "t_ep000004")
    n = len(a)
    assert torch.allclose(a.steps.get(K.LATENT_GAMMA_NOW), b.steps.get(K.LATENT_GAMMA_NOW)[:n], atol=1e-5)
    assert torch.equal(a.frames.get(K.CAMERA_GRAY), b.frames.get(K.CAMERA_GRAY)[: a.frames.batch_size[0]])


def test_privileged_policies_are_refused_unless_allowed(tmp_path):
    with pytest.raises(
        ValueError, match=r"reads privileged inputs \['priv/extrinsics', 'priv/h_t'\].*allow_privileged"
    ):
        run(cfg(tmp_path, "pretrained:blind_stairs"))
    summary = run(cfg(tmp_path, "pretrained:blind_stairs", seconds=0.2, allow_privileged=True))
    assert summary["latent_source"] == "privileged (mu, delta)"
    meta = json.loads((tmp_path / "t_ep000004" / "log.json").read_text())["meta"]
    assert meta["latent_source"] == "privileged (mu, delta)" and meta["privileged_inputs"]


def test_a_pending_ctrl_c_stops_the_collection_before_a_step(g0_run, tmp_path, monkeypatch):
    from torchloco.trainers import interrupt

    monkeypatch.setattr(interrupt, "_pending", True)  # a SIGINT whose exception Python dropped
    with pytest.raises(KeyboardInterrupt):
        run(cfg(tmp_path, g0_run["checkpoint"]))
    assert not any(p.name.startswith("t_ep") for p in tmp_path.iterdir())


def test_a_missing_camera_and_an_empty_collection_are_named(g0_run, tmp_path):
    with pytest.raises(ValueError, match="env.camera is null"):
        run(cfg(tmp_path, g0_run["checkpoint"], env={"camera": None}))
    with pytest.raises(
        ValueError,
        match=r"wrote no log: no episode ended with a camera frame in 5 control steps of 4 "
        r"robots.*collect.keep_partial=true",
    ):
        run(cfg(tmp_path, g0_run["checkpoint"], seconds=0.05, keep_partial=False))
    with pytest.raises(ValueError, match="collect.seconds = 0"):
        run(cfg(tmp_path, g0_run["checkpoint"], seconds=0))
    assert not any(p.name.startswith("t_ep") for p in tmp_path.iterdir())


def test_cms_trains_on_collected_logs_and_the_vision_system_takes_its_camera(collected, tmp_path):
    """Collect -> +stage=cms -> compose: the checkpoint records the logs' camera rate, which the vision system
    then asks of the camera."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    from helpers.deployed import lookahead_teacher, train_g0 as train
    from torchloco.eval.system import compose, with_policy_camera
    from torchloco.trainers.cms import load_vision_checkpoint
    from torchloco.trainers.cms import run as cms

    out, _ = collected
    logs = [str(r) for r in sorted(find_runs(out)) if r.name != "authors"]
    conf = str(__import__("pathlib").Path(__file__).resolve().parents[2] / "conf")
    with initialize_config_dir(config_dir=conf, version_base="1.3"):
        cfg = hydra_compose(
            "config",
            overrides=[
                "+stage=cms",
                f"run_dir={tmp_path / 'cms'}",
                f"data.logs=[{','.join(logs)}]",
                "cms.epochs=1",
                "cms.vision.width_mult=0.5",
                "cms.vision.height=24",
                "cms.vision.width=32",
                "cms.vision.targets=[gamma_ahead]",
                "data.labels.mode=time",
                "data.labels.shift=0.3",
                "data.val_fraction=0",
                "device=cpu",
            ],
        )
    summary = cms(cfg)
    assert summary["camera_rate"] == 15.0 and summary["samples"]["train"] >= 20
    _, sample_cfg, state = load_vision_checkpoint(summary["checkpoint"])
    assert state["camera_rate"] == 15.0 and sample_cfg.frame_spacing == 4
    policy = train(tmp_path / "g0", teacher=str(lookahead_teacher(tmp_path / "lookahead.pt")), iterations=1)[
        "checkpoint"
    ]
    system = compose(policy, summary["checkpoint"])
    assert with_policy_camera({"camera_rate": 15.0}, system)["camera"] == {"width": 32, "height": 24}
    with pytest.raises(ValueError, match="env.camera_rate=15"):
        with_policy_camera({"camera_rate": 10.0}, system)
