"""``make_env`` with worker processes: the curriculum helpers work before the first reset; the
dropped-contact share is read from every worker; reward scales reach every worker."""

import torch

from torchloco import keys
from torchloco.envs import (
    EnvConfig,
    curriculum_state,
    load_curriculum_state,
    make_env,
    physics_overflow,
    set_reward_scales,
)


def test_curriculum_state_round_trips_through_workers_before_any_reset():
    # A resume restores the curriculum before the collector's first reset: the workers are not started yet.
    cfg = EnvConfig(
        num_envs=4,
        episode_length=30,
        push_force=(0.0, 0.0),
        terrain={"mix": {"stairs_up": 1.0}},
        curriculum={"enabled": True, "mode": "performance", "flat_steps": 10, "levels": [0.10, 0.13, 0.16]},
    )
    env = make_env(cfg, num_workers=2)
    try:
        load_curriculum_state(env, {"frames": 20, "level": 0, "world_levels": [2, 1, 0, 1]})
        state = curriculum_state(env)
        assert state["level"] == 0 and state["world_levels"] == [
            2,
            1,
            0,
            1,
        ]  # worker 0 holds worlds 0-1, worker 1 worlds 2-3
        td = env.reset()
        assert td["log", "terrain_kind"].shape == (2, 2, 1)  # [workers, envs per worker, 1]
        assert curriculum_state(env)["world_levels"] == [2, 1, 0, 1]  # a reset keeps the restored levels
        kinds = ["stairs_up", "flat", "stairs_up", "flat"]  # each worker takes its slice of the saved kinds
        load_curriculum_state(env, {"frames": 20, "level": 0, "world_levels": [2, 1, 0, 1], "world_kinds": kinds})
        env.reset()
        assert curriculum_state(env)["world_kinds"] == kinds
    finally:
        env.close()


def test_physics_overflow_is_read_from_every_worker_and_restarts():
    # njmax 8 cannot hold a standing robot's four foot contacts (16 rows) once it has landed.
    cfg = EnvConfig(num_envs=4, episode_length=200, push_force=(0.0, 0.0), njmax=8, nconmax=4)
    env = make_env(cfg, num_workers=2)
    try:
        td = env.reset()
        for _ in range(60):
            td["action"] = torch.zeros(2, 2, 12)
            _, td = env.step_and_maybe_reset(td)
        share = physics_overflow(env)
        assert 0.1 < share <= 1.0
        assert physics_overflow(env) == 0.0  # read and restarted in both workers, no step since
    finally:
        env.close()


def test_reward_scales_reach_every_worker():
    cfg = EnvConfig(num_envs=4, episode_length=50, push_force=(0.0, 0.0), reward_scales={"flat_low_trunk": -200.0})
    env = make_env(cfg, num_workers=2)
    try:
        in_force = set_reward_scales(env, {})  # {}: a question, nothing changes
        assert in_force["survival"] == 9.0 and in_force["flat_low_trunk"] == -200.0

        def survival_terms():
            td = env.reset()
            td["action"] = torch.zeros(2, 2, 12)
            return env.step(td)[("next", *keys.REWARD_TERMS, "survival")]  # [workers, envs per worker, 1]

        assert torch.allclose(survival_terms(), torch.full((2, 2, 1), 0.09))  # 9 x 1 (flat) x total scale 0.01
        after = set_reward_scales(env, {"survival": 18, "flat_low_trunk": -600})
        assert after["survival"] == 18.0 and after["flat_low_trunk"] == -600.0
        assert torch.allclose(survival_terms(), torch.full((2, 2, 1), 0.18))  # both workers compute with it
    finally:
        env.close()
