"""Performance curriculum: each world's stair level follows how far its robot walked."""

import pytest
import torch
from tensordict import TensorDict

from torchloco import keys
from torchloco.envs.config import CurriculumConfig, EnvConfig
from torchloco.envs.curriculum import Curriculum
from torchloco.sim.terrain import KIND_INDEX

LEVELS = (0.10, 0.13, 0.16)


def _cur(**kw):
    cfg = CurriculumConfig(enabled=True, mode="performance", flat_steps=100, levels=LEVELS, **kw)
    cur = Curriculum(cfg, {"flat": 0.1, "stairs_up": 0.9})
    cur.init_worlds(4)
    return cur


def test_levels_move_up_down_and_stay_in_range():
    cur = _cur(promote_distance=2.0, demote_fraction=0.5)
    ids = torch.arange(4)
    assert not len(cur.report(ids, torch.full((4,), 9.0), torch.full((4,), 5.0)))  # flat phase: no grading
    assert cur.update(150) and cur.level == 0 and not cur.update(10_000)  # one stairs phase, whatever the frames
    walked = torch.tensor([2.5, 1.0, 3.0, 0.5])
    asked = torch.tensor([5.0, 1.5, 5.0, 5.0])  # world 1 fell early but kept up; world 3 stood still
    changed = cur.report(ids, walked, asked)
    assert cur.world_levels.tolist() == [1, 0, 1, 0] and changed.tolist() == [0, 2]
    cur.report(ids, torch.full((4,), 9.0), torch.full((4,), 5.0))
    cur.report(ids, torch.full((4,), 9.0), torch.full((4,), 5.0))
    assert cur.world_levels.tolist() == [2, 2, 2, 2]  # capped at the top level
    cur.report(torch.tensor([1]), torch.tensor([0.2]), torch.tensor([5.0]))
    lo, hi = cur.world_height_range(ids)
    assert hi.tolist() == pytest.approx([0.16, 0.13, 0.16, 0.16]) and lo.tolist() == pytest.approx(
        [0.13, 0.10, 0.13, 0.13]
    )


def test_world_levels_checkpoint_and_resume():
    cur = _cur()
    cur.update(150)
    cur.report(torch.tensor([2]), torch.tensor([5.0]), torch.tensor([5.0]))
    state = cur.state_dict()
    assert state["world_levels"] == [0, 0, 1, 0]
    back = _cur()
    back.load_state_dict(state)
    assert back.world_levels.tolist() == [0, 0, 1, 0] and back.level == 0
    with pytest.raises(ValueError, match="world levels"):
        back.load_state_dict({**state, "world_levels": [0, 1]})


def test_resume_under_another_flat_phase_warns_and_names_both_levels(caplog):
    # a checkpoint saved on stairs (a 4 M-frame flat phase) resumed under a 40 M-frame one goes back
    # to flat ground: that must not happen without a word
    cur = _cur()
    cur.update(150)
    state = cur.state_dict()
    with caplog.at_level("WARNING"):
        _cur().load_state_dict(state)
    assert not caplog.text
    longer = Curriculum(
        CurriculumConfig(enabled=True, mode="performance", flat_steps=1000, levels=LEVELS),
        {"flat": 0.1, "stairs_up": 0.9},
    )
    longer.init_worlds(4)
    with caplog.at_level("WARNING"):
        longer.load_state_dict(state)
    assert "level 0 after 150 frames" in caplog.text and "flat_steps=1000" in caplog.text
    assert "at level -1" in caplog.text
    longer.update(150)
    assert longer.level == -1 and longer.mix() == {"flat": 1.0}


def test_worlds_can_start_the_stairs_spread_over_levels():
    cfg = CurriculumConfig(enabled=True, mode="performance", flat_steps=100, levels=LEVELS, init_max_level=1)
    cur = Curriculum(cfg, {"stairs_up": 1.0})
    cur.init_worlds(200, torch.Generator().manual_seed(0))
    flat_phase = cur.state_dict()  # a checkpoint of the flat phase: levels all 0, not yet used
    assert cur.world_levels.sum() == 0
    cur.update(150)  # the stairs begin
    counts = torch.bincount(cur.world_levels, minlength=3).tolist()
    assert counts[2] == 0 and min(counts[:2]) > 60  # levels 0 and 1, about half each
    resumed = Curriculum(cfg, {"stairs_up": 1.0})
    resumed.init_worlds(200, torch.Generator().manual_seed(1))
    resumed.load_state_dict(flat_phase)
    resumed.update(150)  # resumed from the flat phase: the spread is drawn when the stairs begin
    assert 0 < resumed.world_levels.sum() < 200
    stairs_phase = cur.state_dict()
    again = Curriculum(cfg, {"stairs_up": 1.0})
    again.init_worlds(200)
    again.load_state_dict(stairs_phase)
    again.update(200)
    assert again.world_levels.tolist() == stairs_phase["world_levels"]  # a stairs-phase resume keeps its levels
    with pytest.raises(ValueError, match="init_max_level"):
        CurriculumConfig(levels=LEVELS, init_max_level=3)


def test_env_built_in_the_stairs_phase_uses_each_worlds_level():
    from torchloco.envs.locomotion import LocomotionEnv

    env = LocomotionEnv(
        EnvConfig(
            num_envs=6,
            episode_length=60,
            terrain={"mix": {"stairs_up": 1.0}},
            curriculum={"enabled": True, "mode": "performance", "flat_steps": 0, "levels": LEVELS, "init_max_level": 2},
        )
    )
    levels = env.curriculum.world_levels
    riser = env.sim.terrain.step_height  # per world [m]
    hi = torch.tensor(LEVELS)[levels]
    assert len(levels.unique()) > 1
    assert torch.all(riser <= hi + 1e-6) and torch.all(riser >= torch.tensor((0.10,) + LEVELS)[levels] - 1e-6)


def test_bad_mode_is_rejected():
    with pytest.raises(ValueError, match="curriculum.mode"):
        CurriculumConfig(mode="vibes")


def test_env_promotes_a_robot_that_walked_far_and_gives_it_higher_stairs(caplog):
    from torchloco.envs.locomotion import LocomotionEnv

    env = LocomotionEnv(
        EnvConfig(
            num_envs=4,
            episode_length=60,
            push_force=(0.0, 0.0),
            terrain={"mix": {"stairs_up": 1.0}},
            curriculum={
                "enabled": True,
                "mode": "performance",
                "flat_steps": 10,
                "levels": list(LEVELS),
                "flat_fraction": 0.0,
            },
        )
    )
    env.reset()
    env.curriculum_update(20)
    env.reset()  # the stairs phase starts: every world on level 0 (10 cm risers)
    assert env.terrain_kinds() == ["stairs_up"] * 4
    assert torch.allclose(env.sim.terrain.step_height, torch.full((4,), 0.10))
    env._state["odometry"][:] = torch.tensor([[3.0], [1.0], [0.0], [0.0]])
    env._state["cmd_odometry"][:] = 1.0
    env.reset(TensorDict({keys.RESET: torch.tensor([[True], [True], [False], [False]])}, batch_size=[4]))
    assert env.curriculum.world_levels.tolist() == [1, 0, 0, 0]
    h = env.sim.terrain.step_height
    assert 0.10 <= float(h[0]) <= 0.13 + 1e-6 and float(h[1]) == pytest.approx(0.10)
    assert int(env.sim.terrain.kind[0]) == KIND_INDEX["stairs_up"]
    # A second worker's env takes its own slice of a two-worker checkpoint.
    env.cfg.episode_id_offset = 1
    env.load_curriculum_state({"frames": 20, "level": 0, "world_levels": [0, 0, 0, 0, 2, 2, 1, 0]})
    assert env.curriculum.world_levels.tolist() == [2, 2, 1, 0]
    # Every worker restores the same state; only the first warns of a level this config puts elsewhere
    # (each of a multi-worker run's workers used to repeat the warning).
    moved = {"frames": 20, "level": -1, "world_levels": [0] * 8}
    with caplog.at_level("WARNING"):
        env.load_curriculum_state(moved)
    assert not caplog.text
    env.cfg.episode_id_offset = 0
    with caplog.at_level("WARNING"):
        env.load_curriculum_state(moved)
    assert "resumed curriculum was at level -1 after 20 frames" in caplog.text


def test_level_summary_splits_the_kinds():
    from torchloco.envs.locomotion import LocomotionEnv

    env = LocomotionEnv(
        EnvConfig(
            num_envs=4,
            episode_length=60,
            terrain={"mix": {"stairs_up": 0.5, "stairs_down": 0.5}},
            curriculum={
                "enabled": True,
                "mode": "performance",
                "flat_steps": 0,
                "levels": list(LEVELS),
                "flat_fraction": 0.0,
            },
        )
    )
    kinds = env.sim.terrain.kind
    env.curriculum.world_levels[:] = torch.where(kinds == KIND_INDEX["stairs_down"], 2, 0)  # down at the top
    text = env.terrain_curriculum.level_summary()
    assert "stairs_up 0.100 m" in text and "stairs_down 0.160 m" in text
    assert "top riser per world 0.130 m on average (50% at the highest level" in text


def _up_down_env(n=8):
    from torchloco.envs.locomotion import LocomotionEnv

    return LocomotionEnv(
        EnvConfig(
            num_envs=n,
            episode_length=60,
            push_force=(0.0, 0.0),
            terrain={"mix": {"stairs_up": 0.5, "stairs_down": 0.5}},
            curriculum={
                "enabled": True,
                "mode": "performance",
                "flat_steps": 0,
                "levels": list(LEVELS),
                "flat_fraction": 0.0,
            },
        )
    )


def test_a_world_keeps_its_kind_when_its_level_moves():
    # Regression: a promoted world drew a new kind from the mix, so up-stairs worlds got the risers
    # that other worlds had earned walking down.
    env = _up_down_env()
    env.reset()
    kinds = env.terrain_kinds()
    assert sorted(set(kinds)) == ["stairs_down", "stairs_up"]
    for _ in range(4):  # every robot walks far: every world moves up, four times over
        env._state["odometry"][:] = 5.0
        env._state["cmd_odometry"][:] = 5.0
        env.reset(TensorDict({keys.RESET: torch.ones(8, 1, dtype=torch.bool)}, batch_size=[8]))
        assert env.terrain_kinds() == kinds
    assert env.curriculum.world_levels.tolist() == [2] * 8
    env._state["odometry"][:] = 0.0  # and back down
    env._state["cmd_odometry"][:] = 5.0
    env.reset(TensorDict({keys.RESET: torch.ones(8, 1, dtype=torch.bool)}, batch_size=[8]))
    assert env.terrain_kinds() == kinds and env.curriculum.world_levels.tolist() == [1] * 8


def test_resume_gives_each_level_back_its_kind():
    env = _up_down_env()
    env.reset()
    env._state["odometry"][:] = torch.tensor([[5.0]] * 4 + [[1.0]] * 4)
    env._state["cmd_odometry"][:] = 1.0
    env.reset(TensorDict({keys.RESET: torch.ones(8, 1, dtype=torch.bool)}, batch_size=[8]))
    state = env.curriculum_state()
    assert state["world_kinds"] == env.terrain_kinds() and state["world_levels"] == [1] * 4 + [0] * 4
    other = _up_down_env()  # built with its own random kinds
    other.load_curriculum_state(state)
    other.reset()
    assert other.terrain_kinds() == state["world_kinds"]
    assert other.curriculum.world_levels.tolist() == state["world_levels"]
    env.terrain_curriculum.stale[0] = True  # a world still waiting for new terrain saves no kind: it draws one
    assert env.curriculum_state()["world_kinds"][0] is None
    with pytest.raises(ValueError, match="terrain kinds.*unknown"):
        other.load_curriculum_state({**state, "world_kinds": ["lava"] * 8})
    with pytest.raises(ValueError, match="3 terrain kinds for this env's 8 worlds"):
        other.load_curriculum_state({**state, "world_kinds": ["flat"] * 3})


def test_resume_under_another_flat_share_warns_that_the_saved_kinds_stay(caplog):
    # The saved kinds win at a resume (above), so a changed mix would have gone on unapplied, unsaid.
    env = _up_down_env(n=64)
    env.reset()
    state = env.curriculum_state()  # no flat worlds
    with caplog.at_level("WARNING"):
        _up_down_env(n=64).load_curriculum_state(state)
    assert "saved terrain kinds" not in caplog.text
    from torchloco.envs.locomotion import LocomotionEnv

    other = LocomotionEnv(
        EnvConfig(
            num_envs=64,
            episode_length=60,
            push_force=(0.0, 0.0),
            terrain={"mix": {"flat": 0.5, "stairs_up": 0.25, "stairs_down": 0.25}},
            curriculum={"enabled": True, "mode": "performance", "flat_steps": 0, "levels": list(LEVELS)},
        )
    )
    with caplog.at_level("WARNING"):
        other.load_curriculum_state(state)
    assert "keep their saved terrain kinds: 0% flat, not the 50%" in caplog.text
    other.reset()
    assert other.terrain_kinds() == state["world_kinds"]  # the warning changes nothing


def test_worlds_waiting_for_a_fresh_draw_draw_even_when_their_level_moves():
    # Regression: after a resume without kinds, worlds whose level moved (mostly those walking down)
    # kept their kinds while the rest drew new ones, so the mix drifted towards stairs down.
    env = _up_down_env(n=64)
    env.reset()
    before = env.terrain_kinds()
    env.load_curriculum_state({"frames": 0, "level": 0, "world_levels": [0] * 64})  # no kinds saved
    env._state["odometry"][:] = 5.0  # every robot walked far: every level moves
    env._state["cmd_odometry"][:] = 5.0
    env.reset(TensorDict({keys.RESET: torch.ones(64, 1, dtype=torch.bool)}, batch_size=[64]))
    assert env.curriculum.world_levels.tolist() == [1] * 64
    after = env.terrain_kinds()
    assert after != before  # drawn again (all 64 the same by chance: 2^-64)
    assert 16 <= after.count("stairs_up") <= 48  # and from the 50/50 mix
