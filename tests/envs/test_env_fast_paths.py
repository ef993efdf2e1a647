"""The GPU-minded fast paths give the same results as TorchRL's generic ones.

``LocomotionEnv.maybe_reset`` replaces TorchRL's reset-and-merge; the per-step pass is replayed as
a CUDA graph on GPUs, which is only correct while every tensor it reads keeps its storage.
"""

import pytest
import torch

from torchloco import keys
from torchloco.envs.config import EnvConfig

CFG = dict(num_envs=6, episode_length=25, terrain={"mix": {"flat": 1, "stairs_up": 1}})


def _env(**kw):
    from torchloco.envs.locomotion import LocomotionEnv

    return LocomotionEnv(EnvConfig(**{**CFG, **kw}))


def _rollout(env, steps=60):
    gen = torch.Generator().manual_seed(3)
    td = env.reset()
    out = []
    for _ in range(steps):
        td.set(keys.ACTION, 0.8 * torch.randn(6, 12, generator=gen))
        stepped, td = env.step_and_maybe_reset(td)
        out.append(stepped.exclude(keys.ACTION).clone())
        out.append(td.exclude(keys.ACTION).clone())
    return out


def test_fast_maybe_reset_matches_torchrl():
    fast, generic = _env(seed=11), _env(seed=11)
    generic.fast_reset = False
    a, b = _rollout(fast), _rollout(generic)
    resets = sum(int(t["next", keys.DONE].sum()) for t in a[::2])
    assert resets >= 6, "the test needs episodes that end (truncation at 25 steps)"
    for x, y in zip(a, b):
        for key in y.keys(True, True):
            assert torch.equal(x[key], y[key]), key


def test_state_tensors_keep_their_storage():
    # A CUDA graph reads fixed addresses: state must be updated in place, never rebound.
    env = _env(seed=2, curriculum={"enabled": True, "flat_steps": 10, "level_steps": 10})
    tensors = {
        **env._state,
        "timers": env.events.timers,
        "domain": env._domain_in_force,
        "kind": env._kind,
        "on_stairs": env._on_stairs,
        "exploded": env._exploded_seen,
        "targets": env.sim.joint_targets,
        "kp": env.sim.kp,
        "strength": env.sim.motor_strength,
        "corners": env.sim.heights.corners,
    }
    ptrs = {k: v.data_ptr() for k, v in tensors.items()}
    env.curriculum_update(1000)  # terrain changes as worlds reset
    _rollout(env, steps=40)
    now = {
        **env._state,
        "timers": env.events.timers,
        "domain": env._domain_in_force,
        "kind": env._kind,
        "on_stairs": env._on_stairs,
        "exploded": env._exploded_seen,
        "targets": env.sim.joint_targets,
        "kp": env.sim.kp,
        "strength": env.sim.motor_strength,
        "corners": env.sim.heights.corners,
    }
    assert {k: v.data_ptr() for k, v in now.items()} == ptrs


def test_terrain_flags_follow_changes_made_on_the_simulator():
    from torchloco.sim.terrain import KIND_INDEX, sample_terrain

    env = _env(seed=4)
    env.reset()
    params = sample_terrain(env.cfg.terrain, 6, torch.Generator().manual_seed(0), kinds=["stairs_up"] * 6)
    env.sim.set_terrain(torch.arange(6), params)
    td = env.reset()
    assert bool(env._on_stairs.all())
    assert bool((td[keys.LOG, "terrain_kind"] == KIND_INDEX["stairs_up"]).all())


def test_graphed_pass_runs_eagerly_off_gpu():
    from torchloco.envs.graphed import GraphedPass

    x = torch.zeros(3)

    def fn():
        x.add_(1)
        return {"a": x * 2, "b": x > 1}

    p = GraphedPass(fn, [x], enabled=False)
    assert torch.equal(p()["a"], torch.full((3,), 2.0)) and not p.captured
    # Packing round-trips every key with its shape and dtype (the layout used for graph replays).
    out = fn()
    p._plan(out)
    back = p._unpack(p._pack(out))
    assert all(torch.equal(back[k], v) and back[k].dtype == v.dtype for k, v in out.items())


def test_packed_merge_takes_new_values_only_in_masked_worlds():
    from torchloco.envs.graphed import GraphedPass

    def outputs(scale):
        return {
            "a": scale * torch.ones(4, 3),
            ("n", "b"): torch.full((4, 1), scale > 1),
            "c": scale * torch.ones(4, 2, 2),
        }

    p = GraphedPass(lambda: outputs(1.0), [], enabled=False)
    p.pack_eagerly = True
    p()  # eager, packed: last_packed holds the buffers of outputs(1.0)
    old = [b.clone() for b in p.last_packed]
    new = p._pack(outputs(5.0))
    mask = torch.tensor([True, False, False, True])
    merged = p.merge_where(mask, new, old)
    for key, value in outputs(5.0).items():
        expect = torch.where(mask.view(-1, *([1] * (value.dim() - 1))), value, outputs(1.0)[key])
        assert torch.equal(merged[key], expect), key


def test_device_mask_reset_matches_host_reset():
    # The GPU path resets done worlds by a device mask, never learning their ids on the host.
    on_device, on_host = _env(seed=5), _env(seed=5)
    on_device.device_reset, on_host.device_reset = True, False
    a, b = _rollout(on_device), _rollout(on_host)
    assert sum(int(t["next", keys.DONE].sum()) for t in a[::2]) >= 6
    for x, y in zip(a, b):
        for key in y.keys(True, True):
            assert torch.equal(x[key], y[key]), key


def test_device_reset_defers_to_host_when_terrain_is_due():
    env = _env(seed=6, curriculum={"enabled": True, "flat_steps": 10, "level_steps": 10})
    env.device_reset = True
    env.reset()
    assert env.resets.on_device()
    env.curriculum_update(1000)  # every world is due new terrain at its next reset
    assert not env.resets.on_device()


def test_reset_draws_are_renewed_and_recorded():
    env = _env(seed=8, randomization={"enabled": True})
    env.device_reset = True
    td = env.reset()
    first = env._draws.host.clone()
    for _ in range(30):  # episodes last 25 steps
        td.set(keys.ACTION, torch.zeros(6, 12))
        stepped, td = env.step_and_maybe_reset(td)
        done = stepped["next", keys.DONE].reshape(-1)
        if bool(done.any()):
            break
    assert bool(done.any())
    for _ in range(10):  # the next periodic host step renews the rows the resets used
        td.set(keys.ACTION, torch.zeros(6, 12))
        _, td = env.step_and_maybe_reset(td)
    assert not bool(env._reset_since.any())
    assert not torch.equal(env._draws.host[done], first[done])
    assert torch.equal(env._draws.host[~done], first[~done])
    # What the simulator runs with is what its host record says.
    assert torch.equal(env.sim.kp.cpu(), env.sim.domain.kp)
    assert torch.equal(env.sim.motor_strength.cpu(), env.sim.domain.motor_strength)


def test_packed_merge_matches_the_per_key_merge():
    # On a GPU both passes are graphs with packed outputs, and resets are merged one dtype at a time.
    packed, plain = _env(seed=9), _env(seed=9)
    for env in (packed, plain):
        env.device_reset = True
    calls = []
    for graphed in (packed._step_pass_graph, packed._reset_pass_graph):
        graphed.pack_eagerly = True
    merge = packed._reset_pass_graph.merge_where
    packed._reset_pass_graph.merge_where = lambda *a: calls.append(1) or merge(*a)
    a, b = _rollout(packed), _rollout(plain)
    assert len(calls) >= 50, "the packed merge was not used"
    for x, y in zip(a, b):
        for key in y.keys(True, True):
            assert torch.equal(x[key], y[key]), key


@pytest.mark.skipif(not torch.cuda.is_available(), reason="CUDA graphs need a GPU")
def test_an_invalidated_graph_records_the_python_numbers_anew():
    # A reward schedule changes a Python float that the env's step pass multiplies by.
    from torchloco.envs.graphed import GraphedPass

    x = torch.ones(4, device="cuda")
    scale = {"value": 2.0}
    p = GraphedPass(lambda: {"y": x * scale["value"]}, [], enabled=True)
    assert torch.equal(p()["y"], x * 2) and p.captured
    scale["value"] = 3.0
    assert torch.equal(p()["y"], x * 2)  # the recorded graph kept 2.0
    p.invalidate()
    assert torch.equal(p()["y"], x * 3) and p.captured
    assert torch.equal(p()["y"], x * 3)
