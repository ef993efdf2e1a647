"""The Table I sweep (torchloco/eval/table1.py) with the real PPO trainer on the stand-in env and a stand-in
evaluation: runs resume in segments, finished runs and evaluations are reused, the table and its JSON
carry the paper's numbers, and bad input is refused before anything is trained."""

import dataclasses
import json
import math

import pytest

from torchloco.eval.table1 import run
from torchloco.eval.table1_config import PAPER, table1_config
from torchloco.eval.table1_report import aggregate, markdown, spread
from torchloco.checkpoint import CheckpointError, load_checkpoint
from torchloco.trainers.ppo import PPOTrainer

SMALL_MODEL = {
    "mu_hidden": [16],
    "delta_hidden": [8],
    "actor_hidden": [32],
    "lookahead_actor_hidden": [32],
    "critic_hidden": [32],
}
N, T = 8, 8  # robots, steps per iteration


def base_cfg(out, blind, iterations=3, **train):
    return {
        "seed": 0,
        "device": "cpu",
        "model": dict(SMALL_MODEL),
        "env": {"num_envs": N, "max_steps": 6},
        "algo": {"num_envs": N, "steps_per_env": T, "epochs": 1, "minibatches": 2, "lr": 1e-3},
        "train": {
            "max_frames": N * T * iterations,
            "checkpoint_every": 1,
            "keep_last": 0,
            "num_workers": 1,
            "loggers": [],
            "export": False,
            "env_module": "helpers.point_env",
            "init_from": str(blind),
            **train,
        },
        "table1": {
            "distances": [0.15, 0.05],
            "eval_seeds": [0, 1],
            "episodes": 4,
            "out_dir": str(out / "table"),
            "tests": {"stairs": {"kinds": ["stairs_up", "stairs_down"], "stair_height": [0.10, 0.17]}, "flat": {}},
            "terrains": {"stairs": {"mix": {"stairs_up": 1.0, "stairs_down": 1.0}}, "flat": {"mix": {"flat": 1.0}}},
            "figure": True,
        },
    }


class FakeEval:
    """Stands in for torchloco.eval.run.run: metrics from the lookahead distance and the seed; counts its calls."""

    def __init__(self):
        self.calls = []

    def __call__(self, cfg):
        self.calls.append(cfg)
        blind = "lookahead" not in cfg["eval"]["checkpoint"]
        d = 0.0 if blind else cfg["env"]["lookahead"]
        s = cfg["seed"]
        return {
            "episodes": cfg["eval"]["episodes"],
            "success_rate": 0.5 + d + 0.01 * s,
            "time_to_fall": 0.8 + d,
            "distance": 4.0 + d,
            "smoothness": 30.0 - 10 * d,
            "checkpoint": cfg["eval"]["checkpoint"],
        }


@pytest.fixture(scope="module")
def blind(tmp_path_factory):
    out = tmp_path_factory.mktemp("blind")
    cfg = {k: v for k, v in base_cfg(out, "unused", iterations=1).items() if k != "table1"}
    cfg.update(stage="blind", run_dir=str(out))
    cfg["train"].pop("init_from")
    trainer = PPOTrainer(cfg, log_fn=lambda s: None)
    summary = trainer.train()
    trainer.close()
    return summary["checkpoint"]


def test_sweep_resumes_in_segments_and_reuses_finished_runs_and_evaluations(blind, tmp_path):
    logs = []
    ev = FakeEval()
    # a GPU slice of ~0 minutes: the first run stops after two iterations (the clock starts after the
    # first), unfinished; the call ends there without evaluating
    s1 = run(base_cfg(tmp_path, blind, max_minutes=1e-5), eval_fn=ev, log=logs.append)
    assert (
        not s1["complete"]
        and s1["unfinished"]["run"] == "lookahead_5cm_seed0"
        and s1["trained"] == ["lookahead_5cm_seed0"]
    )
    assert s1["unfinished"]["frames"] == 2 * N * T and not ev.calls
    table = json.loads(open(s1["json"]).read())
    assert table["complete"] is False and "lookahead_5cm_seed0 on stairs" in table["missing"]

    # the next call resumes that run from its last checkpoint, trains the other, then evaluates everything
    s2 = run(base_cfg(tmp_path, blind), eval_fn=ev, log=logs.append)
    assert s2["complete"] and s2["trained"] == ["lookahead_5cm_seed0", "lookahead_15cm_seed0"]
    assert any("lookahead_5cm_seed0: resuming from ckpt_" in line for line in logs)
    assert s2["evaluations"] == 3 * 2 * 2 and s2["evaluations_reused"] == 0  # rows x tests x seeds
    ckpt5 = load_checkpoint(
        sorted((tmp_path / "table" / "train" / "lookahead_5cm_seed0" / "checkpoints").glob("*.pt"))[-1]
    )
    assert ckpt5["frames"] == 3 * N * T and ckpt5["init_from"]["actor"] is True
    lookahead_cfgs = [c for c in ev.calls if "lookahead_15cm" in c["eval"]["checkpoint"]]
    assert {c["env"]["lookahead"] for c in lookahead_cfgs} == {0.15}  # evaluated at its own distance
    assert {c["eval"]["terrain_name"] for c in ev.calls} == {"stairs", "flat"}
    assert all(c["eval"]["stair_height"] == [0.10, 0.17] for c in ev.calls if c["eval"]["terrain_name"] == "stairs")

    table = json.loads(open(s2["json"]).read())
    rows = {r["lookahead_cm"]: r for r in table["rows"]}
    assert sorted(rows) == [0, 5, 15] and rows[15]["paper"] == PAPER[15]
    sr = rows[15]["results"]["stairs"]["success_rate"]
    assert sr["n"] == 2 and sr["mean"] == pytest.approx(0.655) and sr["std"] == pytest.approx(math.sqrt(0.5) * 0.01)
    assert rows[0]["results"]["flat"]["distance"]["mean"] == pytest.approx(4.0)
    md = open(s2["markdown"]).read()
    assert "| 15 cm | 65.5 ± 0.7 | 75 | 0.950 ± 0.000 | 0.95 | 4.15 ± 0.00 | 4.73 | 28.50 ± 0.00 | 30.77 |" in md
    assert "| 0 cm (blind) |" in md and "## stairs (stairs_up, stairs_down; risers 0.10-0.17 m)" in md
    assert open(s2["figure"], "rb").read(8) == b"\x89PNG\r\n\x1a\n"

    # a third call trains nothing and evaluates nothing
    calls = len(ev.calls)
    s3 = run(
        base_cfg(tmp_path, blind),
        eval_fn=ev,
        log=logs.append,
        train_fn=lambda cfg: pytest.fail(f"trained {cfg['run_dir']} again"),
    )
    assert s3["complete"] and s3["trained"] == [] and s3["evaluations"] == 0 and s3["evaluations_reused"] == 12
    assert len(ev.calls) == calls
    # another evaluation setting is a new evaluation; a larger budget resumes the runs
    cfg = base_cfg(tmp_path, blind, iterations=4)
    cfg["table1"]["episodes"] = 6
    s4 = run(cfg, eval_fn=ev, log=logs.append)
    assert s4["trained"] == ["lookahead_5cm_seed0", "lookahead_15cm_seed0"] and s4["evaluations"] == 12


def test_a_train_only_call_trains_every_run_and_leaves_the_evaluations_to_the_next(blind, tmp_path):
    """table1.evaluate=false: a GPU slice trains, a later call (on any machine) evaluates from the same folder."""
    ev = FakeEval()
    cfg = base_cfg(tmp_path, blind)
    cfg["table1"]["evaluate"] = False
    s1 = run(cfg, eval_fn=ev, log=lambda s: None)
    assert s1["trained"] == ["lookahead_5cm_seed0", "lookahead_15cm_seed0"] and not ev.calls
    assert not s1["complete"] and len(s1["missing"]) == 3 * 2 and "unfinished" not in s1
    s2 = run(base_cfg(tmp_path, blind), eval_fn=ev, log=lambda s: None,
             train_fn=lambda c: pytest.fail(f"trained {c['run_dir']} again"))  # fmt: skip
    assert s2["complete"] and s2["trained"] == [] and s2["evaluations"] == 3 * 2 * 2
    never = dict(eval_fn=ev, log=lambda s: None, train_fn=lambda c: pytest.fail("trained"))
    wider = base_cfg(tmp_path, blind)  # a wider actor is a start the blind one fits, but not these runs
    wider["model"]["lookahead_actor_hidden"] = [64]
    with pytest.raises(
        ValueError,
        match=r"lookahead_5cm_seed0 holds a run trained with other settings than this sweep's \(recorded -> now: "
        r"model.lookahead_actor_hidden: \[32\] -> \[64\]\); expected the same recipe",
    ):
        run(wider, **never)
    other_lr = base_cfg(tmp_path, blind)  # any setting of the recipe, not only the actor: no stale row is reused
    other_lr["algo"]["lr"] = 5e-4
    with pytest.raises(ValueError, match=r"algo.lr: 0.001 -> 0.0005"):
        run(other_lr, **never)
    moved = base_cfg(tmp_path, blind)  # what does not change the policy is no reason to retrain
    moved["train"].update(num_workers=2, loggers=["csv"], checkpoint_every=5)
    assert run(moved, **never)["trained"] == []
    for name in ("lookahead_5cm_seed0", "lookahead_15cm_seed0"):  # runs trained before the record: actor sizes
        (tmp_path / "table" / "train" / name / "table1_run.json").unlink()
    assert run(other_lr, **never)["trained"] == []
    with pytest.raises(
        ValueError, match=r"lookahead_5cm_seed0 holds a run whose actor has hidden sizes \[32\].*is \[64\]"
    ):
        run(wider, **never)
    bad = base_cfg(tmp_path, blind)
    bad["table1"]["evaluate"] = "no"
    with pytest.raises(ValueError, match="table1.evaluate = 'no'; expected true or false"):
        run(bad, eval_fn=ev, log=lambda s: None)


def test_bad_input_is_refused_before_anything_is_trained(blind, tmp_path):
    never = dict(train_fn=lambda cfg: pytest.fail("trained"), eval_fn=lambda cfg: pytest.fail("evaluated"), log=print)
    cfg = base_cfg(tmp_path, blind)
    cfg["table1"]["distances"] = [0.15, 0.01]
    with pytest.raises(
        ValueError,
        match=r"table1.distances: 0.01 m cannot be a lookahead distance \(lookahead = 0.01; "
        r"expected >= 0.05 \[m\]",
    ):
        run(cfg, **never)
    # the init_from of a lookahead run must be a blind policy
    la = PPOTrainer(
        {
            **{k: v for k, v in base_cfg(tmp_path, blind, iterations=1).items() if k != "table1"},
            "stage": "lookahead",
            "run_dir": str(tmp_path / "la"),
        },
        log_fn=lambda s: None,
    )
    la.train()
    la.close()
    with pytest.raises(CheckpointError, match=r"train.init_from='.*la/checkpoints/ckpt_\d+.pt' is a lookahead policy"):
        run(base_cfg(tmp_path, la.checkpoints[-1]), **never)
    cfg = base_cfg(tmp_path, blind)
    cfg["model"]["lookahead_actor_hidden"] = [256, 128]
    with pytest.raises(ValueError, match=r"hidden sizes \[32\] but model.lookahead_actor_hidden is \[256, 128\]"):
        run(cfg, **never)
    cfg = base_cfg(tmp_path, None)
    cfg["train"]["init_from"] = None
    with pytest.raises(ValueError, match="table1.blind is not set"):
        run(cfg, **never)
    cfg = base_cfg(tmp_path, blind)
    cfg["table1"]["tests"]["rough"] = {}
    with pytest.raises(ValueError, match=r"table1.tests \['rough'\] have no terrain"):
        run(cfg, **never)
    with pytest.raises(ValueError, match=r"unknown keys \['distance'\]"):
        table1_config({"blind": "x", "distance": [0.1]})
    with pytest.raises(ValueError, match=r"table1.tests.flat.paper = 'no'; expected true or false"):
        table1_config({"blind": "x", "tests": {"flat": {"paper": "no"}}, "terrains": {"flat": {}}})
    with pytest.raises(ValueError, match="round to the same centimetre"):
        table1_config({"blind": "x", "distances": [0.15, 0.151]})
    assert not (tmp_path / "table" / "train").exists()


def test_spread_and_the_table_of_a_partial_sweep():
    assert spread([0.5, 0.7]) == {
        "mean": pytest.approx(0.6),
        "std": pytest.approx(math.sqrt(0.02)),
        "min": 0.5,
        "max": 0.7,
        "n": 2,
        "values": [0.5, 0.7],
    }
    assert spread([0.4])["std"] == 0.0 and spread([])["mean"] is None
    agg = aggregate(
        [
            {
                "success_rate": 1.0,
                "time_to_fall": 1.0,
                "distance": 2.0,
                "smoothness": 9.0,
                "episodes": 4,
                "success_rate_climbing": 0.5,
            }
        ]
    )
    assert agg["episodes"] == 4 and agg["success_rate_climbing"]["mean"] == 0.5 and "energy" not in agg
    tc = table1_config(
        {
            "blind": "pretrained:blind_stairs",
            "terrains": {"stairs": {"mix": {"stairs_up": 1.0}}, "mixed": {}, "flat": {"mix": {"flat": 1.0}}},
        }
    )
    assert tc.paper_tests == ["stairs", "mixed"] and tc.restrictions("flat") == {"command": [0.45, 0.0]}
    # the same settings read a second time (as a saved table's settings would be) say the same
    assert table1_config(dataclasses.asdict(tc)).paper_tests == ["stairs", "mixed"]
    table = {
        "settings": {"max_frames": 1000, "max_total_minutes": 10, "start": "fresh"},
        "rows": [{"lookahead_cm": 0, "results": {"stairs": agg, "flat": agg}}, {"lookahead_cm": 35, "results": {}}],
        "missing": ["lookahead_35cm_seed0 on stairs"],
    }
    md = markdown(table, tc)
    assert "| 0 cm (blind) | 100.0 ± 0.0 | 58 | 1.000 ± 0.000 | 0.83 | 2.00 ± 0.00 | 4.11 | 9.00 ± 0.00 | 34.19 |" in md
    assert "| 35 cm | — | 74 | — | 0.94 | — | 4.66 | — | 31.43 |" in md
    # flat ground is a check of ours: its section shows no paper numbers
    flat = md[md.index("## flat (flat; command 0.45 m/s, 0.00 rad/s)") :]
    assert "| 0 cm (blind) | 100.0 ± 0.0 | — | 1.000 ± 0.000 | — | 2.00 ± 0.00 | — | 9.00 ± 0.00 | — |" in flat
    assert "Not yet done: lookahead_35cm_seed0 on stairs" in md and "1,000 frames or 10 minutes" in md


def test_table1_presets_compose():
    from pathlib import Path

    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    conf = str(Path(__file__).resolve().parents[2] / "conf")
    with initialize_config_dir(conf, version_base="1.3"):
        paper = compose("config", overrides=["+experiment=table1"])
        stage = compose("config", overrides=["+stage=table1", "train.init_from=pretrained:blind_flat_cpu"])
        single = compose("config", overrides=["+experiment=lookahead_15cm"])
        cpu = compose("config", overrides=["+experiment=table1_stairs_cpu"])
        released = compose("config", overrides=["+experiment=table1_released_actor"])
        released_by_hand = compose(
            "config", overrides=["+experiment=table1", "model.lookahead_actor_hidden=[128,128]"]
        )  # how the recorded released-size table was made: the preset must be that config, in its own folder
    tc = table1_config(OmegaConf.to_container(paper.table1, resolve=True))
    assert (
        paper.stage == "table1"
        and tc.blind == "pretrained:blind_mixed_ckpt"
        and tc.distances == [0.05, 0.15, 0.25, 0.35]
    )
    assert tc.eval_seeds == [0, 1, 2] and tc.episodes == 100 and set(tc.tests) == {"stairs", "mixed", "flat"}
    # the paper's columns under the released evaluation's fall rules, flat ground under the training ones
    assert tc.tests["stairs"] == {
        "kinds": ["stairs_up", "stairs_down"],
        "stair_height": [0.10, 0.17],
        "terminations": "released",
    }
    assert tc.tests["mixed"] == {"terminations": "released"}
    # the CPU preset keeps the rules its recorded table was measured with
    cpu_tests = table1_config(OmegaConf.to_container(cpu.table1, resolve=True)).tests
    assert cpu_tests["stairs"]["terminations"] == cpu_tests["mixed"]["terminations"] == "training"
    assert tc.restrictions("flat") == {"command": [0.45, 0.0]} and tc.paper_tests == ["stairs", "mixed"]
    assert tc.terrains["mixed"]["mix"]["rough"] == 0.2 and tc.out_dir == "runs/table1_lookahead"
    # every run trains as +experiment=lookahead_15cm does, at its own distance
    for key in ("model", "algo", "train"):
        assert paper[key] == single[key], key
    assert {k: v for k, v in paper.env.items() if k != "lookahead"} == {
        k: v for k, v in single.env.items() if k != "lookahead"
    }
    assert (
        stage.stage == "table1"
        and stage.table1.blind == "pretrained:blind_flat_cpu"
        and stage.algo.name == "ppo_released"
    )
    assert list(released.model.lookahead_actor_hidden) == [128, 128] and list(paper.model.lookahead_actor_hidden) == [
        256,
        128,
    ]
    assert released.table1.out_dir == "runs/table1_released_actor"
    released.table1.out_dir = released_by_hand.table1.out_dir
    assert released == released_by_hand


def test_the_recorded_paper_size_table_was_trained_by_the_preset_as_it_stands():
    """experiments/table1_paper_actor_gpu keeps each run's recipe: +experiment=table1 must still train those runs."""
    from pathlib import Path

    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from torchloco.configutil import differences
    from torchloco.eval.table1 import base_training_config
    from torchloco.eval.table1_config import plan, table1_config
    from torchloco.eval.table1_runs import recipe_of, train_config_for

    root = Path(__file__).resolve().parents[2]
    with initialize_config_dir(str(root / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=["+experiment=table1"])
    base = base_training_config(cfg)
    node = dict(OmegaConf.to_container(cfg.table1, resolve=True))
    node.setdefault("blind", base["train"]["init_from"])
    tc = table1_config(node)
    record = root / "experiments" / "table1_paper_actor_gpu" / "recipes"
    rows = [row for row in plan(tc) if row.distance is not None]
    assert sorted(f"{row.run_name}.json" for row in rows) == sorted(p.name for p in record.iterdir())
    for row in rows:
        recorded = json.loads((record / f"{row.run_name}.json").read_text())
        assert differences(recorded, recipe_of(train_config_for(base, row, tc, None))) == [], row.run_name
