"""No NaN or inf leaves LocomotionEnv: a world blown up by hand (NaN, inf or absurd but finite state) is
flagged as exploded, terminated with the ``exploded`` cause, handed out as finite values, and reset."""

import pytest
import torch

from torchloco import keys
from torchloco.envs.config import EnvConfig
from torchloco.envs.finite import EXPLODED_BIT, contain_non_finite


def _non_finite_keys(td) -> dict:
    return {
        k: (~torch.isfinite(v)).reshape(v.shape[0], -1).any(-1).nonzero().flatten().tolist()
        for k, v in td.items(True, True)
        if v.is_floating_point() and not bool(torch.isfinite(v).all())
    }


def test_contain_non_finite_flags_zeroes_and_terminates():
    n = 3
    out = {
        keys.PROPRIO: torch.tensor([[1.0, 2.0], [float("nan"), 0.0], [3.0, float("-inf")]]),
        keys.REWARD: torch.tensor([[0.5], [0.5], [float("inf")]]),
        keys.EXPLODED: torch.zeros(n, 1, dtype=torch.bool),
        keys.TERMINATED: torch.zeros(n, 1, dtype=torch.bool),
        keys.TRUNCATED: torch.tensor([[True], [True], [False]]),
        keys.DONE: torch.tensor([[True], [True], [False]]),
        keys.TERMINATION_CAUSE: torch.zeros(n, 1, dtype=torch.long),
    }
    ret = torch.tensor([[1.0], [float("nan")], [2.0]])
    bad = contain_non_finite(out, n, ret)
    assert bad.tolist() == [False, True, True]
    assert all(bool(torch.isfinite(v).all()) for v in out.values() if v.is_floating_point())
    assert out[keys.PROPRIO][0].tolist() == [1.0, 2.0] and out[keys.REWARD].flatten().tolist() == [0.5, 0.0, 0.0]
    assert out[keys.EXPLODED].flatten().tolist() == [False, True, True]
    assert out[keys.TERMINATED].flatten().tolist() == [False, True, True]
    assert out[keys.TRUNCATED].flatten().tolist() == [True, False, False]  # terminated, not truncated
    assert out[keys.DONE].flatten().tolist() == [True, True, True]
    assert out[keys.TERMINATION_CAUSE].flatten().tolist() == [0, EXPLODED_BIT, EXPLODED_BIT]
    assert ret.flatten().tolist() == [1.0, 0.0, 2.0]


@pytest.fixture(scope="module")
def env():
    from torchloco.envs.locomotion import LocomotionEnv

    return LocomotionEnv(EnvConfig(num_envs=4, episode_length=60, push_force=(0.0, 0.0)))


# (state, columns, value): the last is finite and slow but absurd, which only the output check catches
BLOW_UPS = [
    ("qd", slice(None), float("nan")),
    ("q", slice(0, 3), float("inf")),
    ("q", slice(3, 7), float("nan")),
    ("qd", slice(None), 3e38),
    ("q", slice(7, None), 1e30),
]


@pytest.mark.parametrize("state,cols,value", BLOW_UPS, ids=[f"{s}-{v:g}" for s, _, v in BLOW_UPS])
def test_a_blown_up_world_is_flagged_finite_and_reset(env, state, cols, value):
    td = env.reset()
    for _ in range(3):
        td = env.step(td.set(keys.ACTION, torch.zeros(4, 12)))["next"]
    before = env.sim._q_all[[0, 2, 3]].clone()
    (env.sim._qd_all if state == "qd" else env.sim._q_all)[1, cols] = value
    out = env.step(td.set(keys.ACTION, torch.zeros(4, 12)))
    nxt = out["next"]
    assert _non_finite_keys(nxt) == {}
    assert nxt[keys.EXPLODED].flatten().tolist() == [False, True, False, False]
    assert nxt[keys.TERMINATED].flatten().tolist() == [False, True, False, False]
    assert int(nxt[keys.TERMINATION_CAUSE][1]) & EXPLODED_BIT
    assert float(nxt[keys.REWARD][1]) == 0.0
    assert not torch.equal(env.sim._q_all[[0, 2, 3]], before)  # the others kept walking (stepped)
    _, td = env.step_and_maybe_reset(out)  # TorchRL resets the terminated world
    assert _non_finite_keys(td) == {} and int(env._state["step"][1]) == 0
    for _ in range(2):
        td = env.step(td.set(keys.ACTION, torch.zeros(4, 12)))["next"]
        assert _non_finite_keys(td) == {} and not bool(td[keys.EXPLODED].any())
