"""Determinism on the CPU, real env: the same seed gives the same rollout bit for bit (every terrain kind,
randomisation, pushes and resets included), and the same training run twice gives the same weights.

Resuming: a one-worker CPU checkpoint holds the learner and the robots (``env_state``: simulator, per-world
buffers and timers, generators, the collector's carried observation), so N iterations + resume + N
iterations are the bits of 2N iterations. A checkpoint without a usable ``env_state`` resumes the learner
and starts the robots afresh (docs/reliability.md#determinism).
"""

import copy

import pytest
import torch

from torchloco import keys
from torchloco.envs.config import EnvConfig

MIX = {"flat": 1.0, "stairs_up": 1.0, "stairs_down": 1.0, "incline_up": 1.0, "rough": 1.0}
ENV = {
    "num_envs": 5,
    "episode_length": 25,
    "terrain": {"mix": MIX, "rough_samples": 40},
    "push_every": 20,
    "randomize_every": 10,
}


def _steps(env, td, gen, steps: int):
    out = []
    for _ in range(steps):
        td.set(keys.ACTION, 1.5 * torch.randn(5, 12, generator=gen))  # beyond the clip: falls and resets
        step, td = env.step_and_maybe_reset(td)
        out.append(step.clone())
    return torch.stack(out, 1), td


def _rollout(seed: int, steps: int = 60):
    from torchloco.envs.locomotion import LocomotionEnv

    env = LocomotionEnv(EnvConfig(**ENV, seed=seed))
    out, _ = _steps(env, env.reset(), torch.Generator().manual_seed(seed), steps)
    env.close()
    return out


def test_same_seed_same_rollout_bit_for_bit():
    a, b, other = _rollout(3), _rollout(3), _rollout(4, steps=3)
    assert bool(a[("next", keys.DONE)].any()), "no episode ended: the resets were not exercised"
    for key in a.keys(True, True):
        assert torch.equal(a[key], b[key]), f"{key} differs between two rollouts of seed 3"
    assert not torch.equal(a[("next", keys.PROPRIO)][:, :3], other[("next", keys.PROPRIO)])


def test_env_state_continues_the_robots_bit_for_bit():
    """A fresh env of the same config, given a mid-episode robots_state, steps on as the original did."""
    from torchloco.envs.locomotion import LocomotionEnv

    a, b = LocomotionEnv(EnvConfig(**ENV, seed=3)), LocomotionEnv(EnvConfig(**ENV, seed=3))
    gen = torch.Generator().manual_seed(0)
    _, td = _steps(a, a.reset(), gen, 37)  # mid-episode, between two batches of interval events
    state, carried, actions = copy.deepcopy(a.robots_state()), td.clone(), gen.get_state()
    expected, _ = _steps(a, td, gen, 60)
    b.reset()  # as a collector does before the state is loaded
    b.load_robots_state(state)
    got, _ = _steps(b, carried, gen.set_state(actions), 60)
    assert bool(expected[("next", keys.DONE)].any()), "no episode ended: the resets were not exercised"
    for key in expected.keys(True, True):
        assert torch.equal(expected[key], got[key]), f"{key} differs after load_robots_state"
    _assert_same(a.robots_state(), b.robots_state(), "env state")
    assert "sim" not in a.state_dict()  # nn.Module's state_dict keeps its contract (torchrl's batched envs call it)
    with pytest.raises(ValueError, match="for 5 robots; this run has 4"):
        LocomotionEnv(EnvConfig(**{**ENV, "num_envs": 4}, seed=3)).load_robots_state(state)
    a.close(), b.close()


SMALL_MODEL = {"mu_hidden": [16], "delta_hidden": [8], "actor_hidden": [32], "critic_hidden": [32]}
N, ENVS, STEPS = 2, 4, 8


def _config(run_dir, iterations: int, resume=None, checkpoint_every: int = 0, envs: int = ENVS) -> dict:
    return {
        "stage": "blind",
        "seed": 7,
        "device": "cpu",
        "run_dir": str(run_dir),
        "env": {**ENV, "num_envs": envs},
        "model": dict(SMALL_MODEL),
        "algo": {"num_envs": envs, "steps_per_env": STEPS, "epochs": 2, "minibatches": 2, "lr": 1e-3},
        "train": {
            "max_frames": envs * STEPS * iterations,
            "checkpoint_every": checkpoint_every,
            "keep_last": 0,
            "num_workers": 1,
            "loggers": [],
            "export": False,
            "resume": resume,
        },
    }


def _train(run_dir, iterations: int, resume=None, checkpoint_every: int = 0):
    from torchloco.trainers.ppo import PPOTrainer

    trainer = PPOTrainer(_config(run_dir, iterations, resume, checkpoint_every), log_fn=lambda s: None)
    try:
        start = copy.deepcopy(trainer.state_dict())  # its tensors are the live ones: copy before training
        summary = trainer.train()
        state = trainer.state_dict()
    finally:
        trainer.close()
    return summary, state, [h["mean_return"] for h in trainer.history], start


def _assert_same(a, b, what: str) -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys(), what
        for k in a:
            _assert_same(a[k], b[k], f"{what}/{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), what
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_same(x, y, f"{what}[{i}]")
    elif isinstance(a, torch.Tensor):
        assert torch.equal(a, b), f"{what} differs"
    else:
        assert a == b or (a != a and b != b), f"{what}: {a!r} != {b!r}"  # NaN == NaN here


LEARNER = ("policy", "value", "optimizer", "lr_schedule", "curriculum", "frames", "iteration")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("determinism")
    first = _train(d / "a", 2 * N, checkpoint_every=N)
    second = _train(d / "b", 2 * N)
    ckpt = d / "a" / "checkpoints" / f"ckpt_{ENVS * STEPS * N:012d}.pt"
    resumed = [_train(d / f"r{i}", 2 * N, resume=str(ckpt)) for i in range(2)]
    return first, second, resumed, ckpt


def test_same_seed_same_training_bit_for_bit(runs):
    (s1, a, ret_a, _), (s2, b, ret_b, _), _, _ = runs
    assert s1["iterations"] == s2["iterations"] == 2 * N
    for k in LEARNER:
        _assert_same(a[k], b[k], k)
    _assert_same(ret_a, ret_b, "mean returns")


def test_resume_continues_from_the_saved_learner_reproducibly(runs):
    from torchloco.checkpoint import load_checkpoint

    (_, full, _, _), _, [(s1, r1, ret1, start), (s2, r2, ret2, _)], ckpt = runs
    saved = load_checkpoint(ckpt)
    assert saved["iteration"] == N and s1["iterations"] == s2["iterations"] == 2 * N
    for k in (*LEARNER, "rng"):  # the resumed trainer, before its first step, is the saved one
        _assert_same(start[k], saved[k], k)
    assert r1["frames"] == full["frames"] == 2 * N * ENVS * STEPS
    for k in LEARNER:  # N + resume + N, twice: the same bits
        _assert_same(r1[k], r2[k], k)
    _assert_same(ret1, ret2, "mean returns")


def test_n_plus_resume_plus_n_is_2n_bit_for_bit(runs):
    (_, full, ret_full, _), _, [(_, resumed, ret_resumed, _), _], ckpt = runs
    from torchloco.checkpoint import load_checkpoint

    assert "env_state" in load_checkpoint(ckpt), "a one-worker CPU checkpoint carries the robots"
    for k in (*LEARNER, "rng", "env_state"):  # the learner, the RNG streams and the robots at the end
        _assert_same(resumed[k], full[k], k)
    assert len(ret_full) == 2 * N and len(ret_resumed) == N
    _assert_same(ret_resumed, ret_full[N:], "mean returns of iterations N+1..2N")


def _resume_log(tmp_path, ckpt, envs: int = ENVS) -> list[str]:
    """The log of a trainer built (not run) to resume from ``ckpt``."""
    from torchloco.trainers.ppo import PPOTrainer

    lines: list[str] = []
    trainer = PPOTrainer(_config(tmp_path / "run", 2 * N, resume=str(ckpt), envs=envs), log_fn=lines.append)
    trainer.close()
    return lines


def test_resume_without_a_usable_env_state_starts_the_robots_afresh(runs, tmp_path):
    from torchloco.checkpoint import load_checkpoint, save_checkpoint

    *_, ckpt = runs
    assert any("the robots continue where the checkpoint left them" in s for s in _resume_log(tmp_path, ckpt))
    other = _resume_log(tmp_path, ckpt, envs=2 * ENVS)
    assert any(
        f"env_state is for {ENVS} robots; this run has {2 * ENVS}: starting the robots afresh" in s for s in other
    )
    older = load_checkpoint(ckpt)
    del older["env_state"]  # as every checkpoint written before env_state, and the pretrained files
    save_checkpoint(tmp_path / "older.pt", older)
    lines = _resume_log(tmp_path, tmp_path / "older.pt")
    assert any("no env_state" in s and "starting the robots afresh" in s for s in lines)
