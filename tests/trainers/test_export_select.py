"""Choosing the exported checkpoint by a screen (``select:``, torchloco/eval/select.py), and the kept
checkpoints of a run's earlier segments, which the export's average or screen may draw on."""

import json
from pathlib import Path

import pytest
import torch

from helpers.checkpoints import save_small_checkpoint
from torchloco import keys
from torchloco.checkpoint import load_checkpoint
from torchloco.deploy.export import load_exported
from torchloco.eval.goal import FLAT_SUCCESS, FLAT_VX_ERROR
from torchloco.eval.select import SelectConfig, choose, screen, select_config
from torchloco.modules import make_models
from torchloco.trainers.ppo import PPOTrainer
from torchloco.trainers.run_export import run_candidates, select_for_export

from test_ppo import FNS, fixed_obs, make_cfg

FLAT = {"mix": {"flat": 1.0}}


def _select(**over) -> dict:
    node = {
        "last": 3,
        "seed": 7,
        "episodes": 2,
        "tests": {"flat": {"terrain": "flat", "command": [0.35, 0.0]}, "stairs": {"terrain": "flat"}},
        "terrains": {"flat": FLAT},
        "floor": ["flat"],
        "line": 0.9,
        "score": "stairs",
    }
    node.update(over)
    return node


def _row(name, flat, stairs, flat_vx_error=0.05):
    return {"checkpoint": name, "success": {"flat": flat, "stairs": stairs}, "vx_error": {"flat": flat_vx_error}}


def test_the_rule_prefers_the_line_then_the_score_then_the_later():
    sc = select_config(_select())
    rows = [_row("a", 0.99, 0.50), _row("b", 0.80, 0.90), _row("c", 0.95, 0.70), _row("d", 0.92, 0.70)]
    assert choose(rows, sc)["checkpoint"] == "d"  # c and d tie on the stairs: the later; b misses the line
    assert choose([_row("a", 0.5, 0.9), _row("b", 0.7, 0.1)], sc)["checkpoint"] == "b"  # none reaches: best floor


def test_the_floor_is_the_goals_line():
    """95 of 100 episodes (0.949999988 in float32) reaches a 0.95 line, as in torchloco.eval.goal; a policy that
    stands still (no falls, tracking error the whole command) does not pass the flat floor."""
    sc = select_config(_select(line=0.95, vx_error_line=0.1))
    f32 = float(torch.tensor(0.95))
    assert choose([_row("a", f32, 0.70), _row("b", 0.99, 0.40)], sc)["checkpoint"] == "a"
    assert choose([_row("a", 1.0, 0.70, flat_vx_error=0.35), _row("b", 0.99, 0.40)], sc)["checkpoint"] == "b"


@pytest.mark.parametrize(
    "over, match",
    [
        ({"last": 0}, "select.last = 0"),
        ({"tests": {}}, "select.tests is empty"),
        ({"tests": {"flat": {"terrain": "grass"}}, "floor": ["flat"], "score": None}, "terrain = 'grass'"),
        ({"floor": ["flat0.55"]}, r"select.floor = \['flat0.55'\]"),
        ({"score": "mixed"}, "select.score = 'mixed'"),
        ({"line": 1.5}, "select.line = 1.5"),
        ({"vx_error_line": 0}, "select.vx_error_line = 0"),
        ({"episods": 3}, "unknown keys"),
    ],
)
def test_bad_select_settings_name_the_value(over, match):
    with pytest.raises(ValueError, match=match):
        select_config(_select(**over))


def test_a_segment_stop_does_not_screen(tmp_path):
    said = []
    assert select_for_export(select_config(_select()), [], "max_minutes", {}, "cpu", tmp_path, said.append) is None
    assert "not the run's budget" in said[0] and not (tmp_path / "select.json").exists()
    assert select_for_export(None, [], "max_frames", {}, "cpu", tmp_path, said.append) is None


def test_the_run_exports_the_screened_checkpoint(tmp_path, monkeypatch):
    """The screen's choice (here the second newest) is what the run exports, and its summary says so."""
    calls = []

    def fake_eval(cfg):
        ckpt = cfg["eval"]["checkpoint"]
        calls.append((Path(ckpt).name, cfg["eval"]["terrain_name"], cfg["seed"], cfg["env"]["terrain"]))
        frames = load_checkpoint(ckpt)["frames"]
        return {"success_rate": 1.0 if frames == 3 * 128 else 0.95, "vx_error": 0.05}

    monkeypatch.setattr("torchloco.eval.run.run", fake_eval)
    cfg = make_cfg(tmp_path, iterations=4, keep_last=3)
    cfg["select"] = _select()
    tr = PPOTrainer(cfg, env_fns=FNS, log_fn=lambda s: None)
    summary = tr.train()
    tr.close()
    kept = summary["checkpoints"]
    assert len(calls) == 3 * 2 and {c[0] for c in calls} == {Path(p).name for p in kept}
    assert all(seed == 7 and terrain == FLAT for _, _, seed, terrain in calls)
    assert summary["export_selected"] == kept[1] and Path(summary["select_screen"]).is_file()
    screen_file = json.loads(Path(summary["select_screen"]).read_text())
    assert screen_file["chosen"] == kept[1] and len(screen_file["rows"]) == 3
    chosen = make_models(cfg["model"]).policy
    chosen.load_state_dict(load_checkpoint(kept[1])["policy"])
    obs = fixed_obs(8)
    flat = torch.cat([obs[keys.PROPRIO], obs[keys.EXTRINSICS], obs[keys.TERRAIN_NOW]], -1)
    with torch.no_grad():
        torch.testing.assert_close(load_exported(summary["export"])(flat), chosen(obs.clone())[keys.ACTION])


def test_a_failed_screen_still_exports_the_final_policy(tmp_path, monkeypatch):
    def broken(cfg):
        raise RuntimeError("no such terrain")

    monkeypatch.setattr("torchloco.eval.run.run", broken)
    cfg = make_cfg(tmp_path, iterations=2, keep_last=2)
    cfg["select"] = _select()
    said = []
    tr = PPOTrainer(cfg, env_fns=FNS, log_fn=said.append)
    summary = tr.train()
    tr.close()
    assert Path(summary["export"]).is_file() and "export_selected" not in summary
    assert any("the screen failed (RuntimeError: no such terrain)" in line for line in said)


def test_a_screen_and_an_average_exclude_each_other(tmp_path):
    cfg = make_cfg(tmp_path / "run", keep_last=3, export_average=2)
    cfg["select"] = _select()
    with pytest.raises(ValueError, match="export_average = 2 and a select"):
        PPOTrainer(cfg, env_fns=FNS, log_fn=lambda s: None)
    assert not (tmp_path / "run").exists()


def test_a_resumed_segment_draws_on_the_earlier_segments_checkpoints(tmp_path):
    """A segment in its own folder (tools/gpu_preset_run.sh) still sees the run's earlier kept checkpoints,
    up to train.keep_last, and never deletes them."""
    first = PPOTrainer(make_cfg(tmp_path / "seg1", iterations=3, keep_last=2), env_fns=FNS, log_fn=lambda s: None)
    s1 = first.train()
    first.close()
    cfg = make_cfg(tmp_path / "seg2", iterations=5, keep_last=3, resume=s1["checkpoint"])
    second = PPOTrainer(cfg, env_fns=FNS, log_fn=lambda s: None)
    s2 = second.train()
    second.close()
    candidates = run_candidates(second._earlier, second.checkpoints, 3)
    assert [str(p) for p in candidates] == [s1["checkpoints"][-1], *s2["checkpoints"][-2:]]
    assert all(Path(p).is_file() for p in s1["checkpoints"])  # the earlier segment's files stay
    # the final checkpoint lists them, so that a third segment sees them too
    assert load_checkpoint(s2["checkpoint"])["run_checkpoints"] == [str(p) for p in candidates]


def test_the_screen_evaluates_on_a_real_env(tmp_path):
    """Each test's terrain and restrictions reach the evaluation; one row per checkpoint, oldest first."""
    small = {"mu_hidden": [8], "delta_hidden": [4], "actor_hidden": [8], "critic_hidden": [8]}
    ckpts = [save_small_checkpoint(tmp_path / f"ckpt_{i}.pt", make_models(small), small, frames=i) for i in (1, 2)]
    sc = SelectConfig(
        last=2,
        seed=3,
        episodes=2,
        num_envs=2,
        tests={"flat0.35": {"terrain": "flat", "command": [0.35, 0.0]}},
        terrains={"flat": FLAT},
        floor=["flat0.35"],
    )
    said = []
    rows = screen(ckpts, {"num_envs": 2, "episode_length": 10}, small, "cpu", sc, said.append)
    assert [r["checkpoint"] for r in rows] == [str(c) for c in ckpts]
    assert all(0.0 <= r["success"]["flat0.35"] <= 1.0 for r in rows) and "ckpt_2.pt: flat0.35" in said[-1]


def test_the_shipped_screen_composes_onto_the_stairs_preset():
    from hydra import compose, initialize_config_dir

    conf = Path(__file__).resolve().parents[2] / "conf"
    with initialize_config_dir(str(conf), version_base="1.3"):
        cfg = compose("config", overrides=["+experiment=blind_stairs_gpu", "+select=goal"])
    sc = select_config(cfg.select)
    assert sc.floor == ["flat0.35", "flat0.55"] and sc.score == "stairs" and sc.seed not in range(5)
    assert (sc.line, sc.vx_error_line) == (FLAT_SUCCESS, FLAT_VX_ERROR)  # the blind goal's flat line
    assert sc.terrains["flat"]["mix"] == {"flat": 1.0} and sc.tests["stairs"]["stair_height"] == [0.10, 0.17]
