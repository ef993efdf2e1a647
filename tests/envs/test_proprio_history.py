"""``keys.PROPRIO_HISTORY``: oldest first, restarted per episode, untouched by other worlds' resets."""

import pytest
import torch

from torchloco import keys
from torchloco.envs.config import EnvConfig
from torchloco.envs.history import ProprioHistory

L = 5


def _env(**kw):
    from torchloco.envs.locomotion import LocomotionEnv

    return LocomotionEnv(
        EnvConfig(
            **{"num_envs": 4, "episode_length": 30, "proprio_history": L, "terrain": {"mix": {"flat": 1.0}}, **kw}
        )
    )


def test_history_is_the_last_observations_and_restarts_at_each_episode():
    env = _env(seed=1)
    gen = torch.Generator().manual_seed(0)
    td = env.reset()
    first = td[keys.PROPRIO]
    assert td[keys.PROPRIO_HISTORY].shape == (4, L, 42)
    # fill rule: a fresh episode's history repeats its first observation
    assert torch.equal(td[keys.PROPRIO_HISTORY], first[:, None].expand(4, L, 42))
    seen = [first]
    for t in range(12):
        td.set(keys.ACTION, 0.5 * torch.randn(4, 12, generator=gen))
        stepped, td = env.step_and_maybe_reset(td)
        seen.append(stepped["next", keys.PROPRIO])
        window = torch.stack(seen[-L:], 1) if len(seen) >= L else None
        if window is not None:  # oldest first, the newest last
            assert torch.equal(stepped["next", keys.PROPRIO_HISTORY], window)
    # a partial reset: world 2 only
    before = td[keys.PROPRIO_HISTORY].clone()
    mask = torch.tensor([False, False, True, False])
    td.set("_reset", mask[:, None])
    fresh = env.reset(td)
    hist = fresh[keys.PROPRIO_HISTORY]
    assert torch.equal(hist[~mask], before[~mask]), "a partial reset changed other robots' histories"
    assert torch.equal(hist[2], fresh[keys.PROPRIO][2].expand(L, 42)), "the reset robot kept its old episode"
    # the next step continues each history from what it held
    td = fresh.clone()
    td.set(keys.ACTION, torch.zeros(4, 12))
    nxt = env.step(td)["next"]
    assert torch.equal(nxt[keys.PROPRIO_HISTORY][:, :-1], hist[:, 1:])
    assert torch.equal(nxt[keys.PROPRIO_HISTORY][:, -1], nxt[keys.PROPRIO])
    env.close()


def test_history_never_crosses_an_episode_end():
    env = _env(seed=3, episode_length=6)
    td = env.reset()
    for _ in range(20):
        td.set(keys.ACTION, torch.zeros(4, 12))
        stepped, td = env.step_and_maybe_reset(td)
        done = stepped["next", keys.DONE].reshape(-1)
        if done.any():  # the step after an episode's end holds only the new episode's first observation
            ids = done.nonzero().flatten()
            assert torch.equal(td[keys.PROPRIO_HISTORY][ids], td[keys.PROPRIO][ids][:, None].expand(-1, L, 42))
    env.close()


def test_history_off_by_default_and_bad_lengths_named():
    assert EnvConfig().proprio_history == 0
    for bad in (-1, 2.5, "50"):
        with pytest.raises(ValueError, match="proprio_history"):
            EnvConfig(proprio_history=bad)
    with pytest.raises(ValueError, match="history length"):
        ProprioHistory(2, 0, 3, "cpu")


def test_buffer_restart_rule_without_an_env():
    h = ProprioHistory(2, 3, 1, "cpu")
    out = h.observe_reset(torch.tensor([[1.0], [2.0]]))
    assert out[:, :, 0].tolist() == [[1, 1, 1], [2, 2, 2]]
    out = h.push(torch.tensor([[3.0], [4.0]]))
    assert out[:, :, 0].tolist() == [[1, 1, 3], [2, 2, 4]]
    h.mark_reset(torch.tensor([False, True]))
    out = h.observe_reset(torch.tensor([[9.0], [7.0]]))
    assert out[:, :, 0].tolist() == [[1, 1, 3], [7, 7, 7]]
    out.fill_(0)  # a handed-out copy never aliases the buffer
    assert h.buffer[0, :, 0].tolist() == [1, 1, 3]
