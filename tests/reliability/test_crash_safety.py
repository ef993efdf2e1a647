"""Crash safety of every file torchloco writes: a child process writes it in a loop with the library's own
writer and is killed with SIGKILL at random moments (``KILLS`` times per kind, each after a random delay).
After every kill each file written before must be whole (it loads, and a file seen earlier has not
changed), and the next child resumes from what is left, as a restarted run would.

Children are forked from the test process (its imports are already done), so a kill and a restart cost
milliseconds. Each test prints ``crash-safety KIND: ...``: how many kills left a partly written temp file
behind (kills that landed inside a write), and how far the writing got.
"""

import dataclasses
import hashlib
import json
import multiprocessing as mp
import os
import random
import signal
import time
import traceback
import warnings
from pathlib import Path

import pytest
import torch

from helpers import point_env
from torchloco.checkpoint import load_checkpoint

KILLS = 20
FORK = mp.get_context("fork")


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _temps(folder: Path) -> set:
    """Temp files and folders of the writers (``.NAME.tmp...``, ``.NAME.old``), with their change times."""
    return {(p, p.stat().st_mtime_ns) for p in folder.rglob(".*") if ".tmp" in p.name or p.name.endswith(".old")}


def _child(target, *args):
    def run():
        try:
            target(*args)
        except BaseException:
            traceback.print_exc()
            os._exit(1)
        os._exit(0)  # never the test process's exit handlers in the child

    return run


def kill_loop(kind: str, target, args: tuple, folder: Path, check, delays: tuple[float, float], seed: int) -> dict:
    """Start ``target(*args)`` in a forked child, SIGKILL it after a random delay, ``check()``; KILLS times."""
    rng = random.Random(seed)
    torn, t0 = 0, time.time()
    for _ in range(KILLS):
        before = _temps(folder)
        proc = FORK.Process(target=_child(target, *args), daemon=True)
        proc.start()
        time.sleep(rng.uniform(*delays))
        os.kill(proc.pid, signal.SIGKILL)
        proc.join(10)
        assert proc.exitcode == -signal.SIGKILL, f"the {kind} writer ended by itself ({proc.exitcode}) before the kill"
        torn += bool(_temps(folder) - before)  # a temp file made or changed by this child: killed inside a write
        check()
    report = {"kills": KILLS, "torn_writes": torn, "seconds": round(time.time() - t0, 1)}
    print(f"crash-safety {kind}: {json.dumps(report)}")
    return report


class Seen:
    """Files seen after earlier kills, by digest: one that is still there must not have changed."""

    def __init__(self):
        self.digests: dict[Path, str] = {}

    def new(self, paths) -> list[Path]:
        """Check the known ones among ``paths``; return the others (then known)."""
        fresh = []
        for p in paths:
            d = _digest(p)
            if p in self.digests:
                assert self.digests[p] == d, f"{p.name} changed after it was written"
            else:
                self.digests[p] = d
                fresh.append(p)
        return fresh


# --- PPO checkpoints: the trainer itself, resumed from its newest checkpoint -------------------------
SMALL_MODEL = {"mu_hidden": [16], "delta_hidden": [8], "actor_hidden": [32], "critic_hidden": [32]}


def _ppo_cfg(run_dir: Path, resume: str | None, iterations: int) -> dict:
    n, t = 16, 8
    return {
        "stage": "blind",
        "seed": 0,
        "device": "cpu",
        "run_dir": str(run_dir),
        "env": {"num_envs": n, "max_steps": 6},
        "model": dict(SMALL_MODEL),
        "algo": {"num_envs": n, "steps_per_env": t, "epochs": 2, "minibatches": 2, "lr": 1e-3},
        "train": {
            "max_frames": n * t * iterations,
            "checkpoint_every": 1,
            "keep_last": 3,
            "num_workers": 1,
            "loggers": [],
            "export": False,
            "resume": resume,
        },
    }


def _newest(folder: Path, pattern: str) -> Path | None:
    files = sorted(folder.glob(pattern))
    return files[-1] if files else None


def _ppo_writer(run_dir: Path) -> None:
    from torchloco.trainers.ppo import EnvFns, PPOTrainer

    fns = EnvFns(
        point_env.make_env, point_env.curriculum_update, point_env.curriculum_state, point_env.load_curriculum_state
    )
    newest = _newest(run_dir / "checkpoints", "ckpt_*.pt")
    trainer = PPOTrainer(_ppo_cfg(run_dir, str(newest) if newest else None, 10**6), env_fns=fns, log_fn=lambda s: None)
    trainer.train()


def test_ppo_checkpoints_survive_kills(tmp_path):
    from torchloco.trainers.ppo import EnvFns, PPOTrainer

    seen, progress = Seen(), []

    def check():
        files = sorted((tmp_path / "checkpoints").glob("ckpt_*.pt"))
        for p in seen.new(files):
            state = load_checkpoint(p)
            assert p.name == f"ckpt_{state['frames']:012d}.pt" and state["iteration"] * 128 == state["frames"]
        progress.append(load_checkpoint(files[-1])["iteration"] if files else 0)

    kill_loop("ppo checkpoint", _ppo_writer, (tmp_path,), tmp_path, check, (0.3, 1.5), seed=1)
    assert progress == sorted(progress) and progress[-1] >= 10, f"the resumed runs did not get on: {progress}"
    newest = _newest(tmp_path / "checkpoints", "ckpt_*.pt")
    fns = EnvFns(
        point_env.make_env, point_env.curriculum_update, point_env.curriculum_state, point_env.load_curriculum_state
    )
    it = load_checkpoint(newest)["iteration"]
    trainer = PPOTrainer(_ppo_cfg(tmp_path, str(newest), it + 1), env_fns=fns, log_fn=lambda s: None)
    try:
        summary = trainer.train()
    finally:
        trainer.close()
    assert summary["iterations"] == it + 1


# --- CMS checkpoints: best.pt, overwritten as the validation error improves ---------------------------
def _cms_model():
    from torchloco.data.samples import SampleConfig
    from torchloco.modules.vision import make_vision_predictor

    cfg = SampleConfig(height=32, width=32, history=30)
    return make_vision_predictor("0.5", 32, 32, 30, target_names=["gamma_now", "gamma_ahead"]), cfg


def _fill(model, epoch: int) -> None:
    with torch.no_grad():
        for p in model.parameters():
            p.fill_(epoch * 1e-3)


def _cms_writer(path: Path) -> None:
    from torchloco.checkpoint import save_checkpoint
    from torchloco.modules.vision import checkpoint_state, load_vision_checkpoint

    if path.is_file():  # fine-tuning from the last best, as +stage=cms cms.finetune.checkpoint does
        model, cfg, state = load_vision_checkpoint(path)
        epoch = state["epoch"] + 1
    else:
        (model, cfg), epoch = _cms_model(), 0
    while True:
        _fill(model, epoch)
        save_checkpoint(path, checkpoint_state(model, cfg, epoch=epoch, val_cms_error=1.0 / (epoch + 1)))
        epoch += 1


def test_cms_checkpoint_survives_kills(tmp_path):
    from torchloco.modules.vision import load_vision_checkpoint

    path, epochs = tmp_path / "best.pt", []

    def check():
        if not path.exists():
            epochs.append(-1)
            return
        model, _, state = load_vision_checkpoint(path)
        assert all(bool((p == state["epoch"] * 1e-3).all()) for p in model.parameters()), "weights of another epoch"
        epochs.append(state["epoch"])

    kill_loop("cms checkpoint", _cms_writer, (path,), tmp_path, check, (0.05, 0.6), seed=2)
    assert epochs == sorted(epochs) and epochs[-1] >= 10, epochs


# --- native rollout logs: committed chunks, appended by a reopened writer -----------------------------
CHUNK = 40


def _rows(start: int, stop: int):
    """Step rows and the frames they name, a function of the row index only."""
    from tensordict import TensorDict

    from torchloco import keys as K

    i = torch.arange(start, stop)
    f = i.float()[:, None]
    steps = TensorDict(
        {
            K.RUN_TIME: i.double() * 0.01,
            K.EPISODE_ID: i // 500,
            K.CAMERA_COUNTER: i // 7,
            K.ROLL_PITCH: f.repeat(1, 2),
            K.COMMAND: f.repeat(1, 4),
            K.LATENT_Z: f.repeat(1, 8),
            K.LATENT_GAMMA_NOW: f,
        },
        [len(i)],
    )
    c = torch.arange((start + 6) // 7, (stop + 6) // 7)  # the frames first named by these rows
    frames = TensorDict(
        {
            K.RUN_TIME: c.double() * 0.07 - 1e-3,
            K.CAMERA_COUNTER: c,
            K.CAMERA_GRAY: (c % 256).to(torch.uint8)[:, None, None].expand(-1, 12, 16).clone(),
        },
        [len(c)],
    )
    return steps, frames


def _log_writer(run_dir: Path) -> None:
    from torchloco.data.native import RolloutWriter

    w = RolloutWriter(run_dir, "gray", meta={"control_hz": 100}, chunk_steps=CHUNK)  # continues after the last chunk
    start = len(list(run_dir.glob("chunk_*"))) * CHUNK
    while True:
        steps, frames = _rows(start, start + CHUNK)
        w.append_frames(frames)
        w.append_steps(steps)  # a full chunk: written and committed here
        start += CHUNK


def test_native_log_chunks_survive_kills(tmp_path):
    from torchloco.data.native import read_native

    run_dir, rows = tmp_path / "run", []

    def check():
        if not (run_dir / "log.json").exists() or not list(run_dir.glob("chunk_*")):
            rows.append(0)
            return
        log = read_native(run_dir)  # every committed chunk, whole and in order
        n = len(log)
        steps, frames = _rows(0, n)
        assert n % CHUNK == 0
        for key in steps.keys(True, True):
            assert torch.equal(log.steps[key], steps[key]), key
        for key in frames.keys(True, True):
            assert torch.equal(log.frames[key], frames[key]), key
        rows.append(n)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # read_native names the uncommitted chunk a kill left
        kill_loop("native log chunk", _log_writer, (run_dir,), tmp_path, check, (0.05, 0.5), seed=3)
    assert rows == sorted(rows) and rows[-1] >= 10 * CHUNK, rows


# --- the CMS buffer dump: a run added and the whole buffer dumped, day after day ----------------------
@pytest.fixture(scope="module")
def cms_logs():
    from torchloco.data import CMSBuffer, SampleConfig
    from torchloco.data.synthetic import make_synthetic_log

    from torchloco import keys as K

    cfg = SampleConfig(height=16, width=16, history=20)
    logs = [make_synthetic_log(f"log{i}", seed=i, n_episodes=1, episode_s=3.0, height=20, width=24) for i in range(3)]
    labels = []
    for log in logs:
        ref = CMSBuffer(5000, cfg)
        ref.add_run(log)
        labels.append(ref.get(ref.indices())[K.CMS_LABEL].clone())
    return cfg, logs, labels


def _buffer_writer(dump: Path, scratch: Path, cfg, logs) -> None:
    from torchloco.data import CMSBuffer
    from torchloco.data.buffer import recover_dump

    scratch.mkdir(exist_ok=True)
    work = Path(os.path.join(scratch, f"s{os.getpid()}"))
    if recover_dump(dump) or (dump / "cms_runs.json").is_file():  # as trainers/cms.build_buffer resumes
        buf = CMSBuffer.loads(dump, scratch_dir=work, remove_scratch=True)
    else:
        buf = CMSBuffer(20_000, cfg, scratch_dir=work, remove_scratch=True)
    while True:
        i = len(buf.runs)
        buf.add_run(dataclasses.replace(logs[i % len(logs)], name=f"run{i:03d}"))
        buf.dumps(dump)


def test_cms_buffer_dump_survives_kills(tmp_path, cms_logs):
    from torchloco import keys as K
    from torchloco.data import CMSBuffer
    from torchloco.data.buffer import recover_dump

    cfg, logs, labels = cms_logs
    dump, runs = tmp_path / "buffer", []

    def check():
        recover_dump(dump)  # what the next reader does first
        if not (dump / "cms_runs.json").is_file():
            assert not runs, "a dump that existed was lost"
            runs.append(0)
            return
        buf = CMSBuffer.loads(dump, scratch_dir=tmp_path / f"check{len(runs)}", remove_scratch=True)
        assert buf.run_names == [f"run{i:03d}" for i in range(len(buf.runs))]
        for i, name in enumerate(buf.run_names):
            assert torch.equal(buf.get(buf.indices([name]))[K.CMS_LABEL], labels[i % len(logs)]), name
        runs.append(len(buf.runs))
        del buf

    kill_loop(
        "cms buffer dump", _buffer_writer, (dump, tmp_path / "scratch", cfg, logs), tmp_path, check, (0.1, 0.8), seed=4
    )
    assert runs == sorted(runs) and runs[-1] >= 5, runs


# --- evaluation summaries (eval.output / evaluate.py --output) ----------------------------------------
def _summary(i: int) -> dict:
    return {
        "stage": "eval",
        "i": i,
        "episodes": 100,
        "success_rate": i / 1e4,
        "by_kind": {f"kind{k}": {"episodes": k, "success_rate": 0.5, "distance": float(i)} for k in range(50)},
        "per_episode": [float(i)] * 2000,
    }


def _eval_writer(folder: Path) -> None:
    from torchloco.eval.report import write_summary

    last = folder / "eval.json"
    i = json.loads(last.read_text())["i"] + 1 if last.exists() else 0
    while True:
        write_summary(last, _summary(i))  # the same output, evaluated again
        if i % 10 == 0:
            write_summary(folder / f"eval_{i:05d}.json", _summary(i))  # one output per checkpoint evaluated
        i += 1


def test_evaluation_json_survives_kills(tmp_path):
    seen, counts = Seen(), []

    def check():
        for p in seen.new(sorted(tmp_path.glob("eval_*.json"))):
            assert json.loads(p.read_text()) == _summary(int(p.stem.split("_")[1]))
        last = tmp_path / "eval.json"
        if last.exists():
            got = json.loads(last.read_text())  # whole: the previous summary or the new one
            assert got == _summary(got["i"])
            counts.append(got["i"])

    kill_loop("evaluation json", _eval_writer, (tmp_path,), tmp_path, check, (0.05, 0.5), seed=5)
    assert counts == sorted(counts) and counts[-1] >= 20, counts


# --- exported policies: policy_<frames>.pt + .json, as recipes/export.py writes into a folder ---------
def _export_writer(folder: Path) -> None:
    from torchloco.deploy.export import export_policy
    from torchloco.modules import make_models

    models = make_models(SMALL_MODEL)
    done = [int(p.stem.split("_")[1]) for p in folder.glob("policy_*.pt")]
    i = max(done) + 1 if done else 0
    while True:
        _fill(models.policy, i)
        export_policy(models.policy, folder / f"policy_{i:05d}.pt", source={"i": i})
        i += 1


def test_exported_policies_survive_kills(tmp_path):
    from torchloco.eval.policy import load_policy_file
    from torchloco.modules import make_models

    from torchloco.deploy.export import FlatPolicy

    seen, counts = Seen(), []
    reference = make_models(SMALL_MODEL).policy
    obs_dim = FlatPolicy(reference).obs_dim

    def check():
        pts = sorted(tmp_path.glob("policy_*.pt"))
        for p in seen.new(pts + [p.with_suffix(".json") for p in pts]):
            if p.suffix != ".pt":
                continue
            loaded = load_policy_file(p)  # the layout is there and the archive loads
            i = json.loads(p.with_suffix(".json").read_text())["source"]["i"]
            _fill(reference, i)
            with torch.no_grad():  # the weights of the export its layout names
                want = FlatPolicy(reference.eval())(torch.ones(1, obs_dim))
                torch.testing.assert_close(loaded.module.module(torch.ones(1, obs_dim)), want, rtol=0, atol=0)
        counts.append(len(pts))

    kill_loop("export", _export_writer, (tmp_path,), tmp_path, check, (0.2, 1.0), seed=6)
    assert counts == sorted(counts) and counts[-1] >= 10, counts
