"""The lifelong stage: two tiny days on the real env (day 1 collects with day 0's vision system and trains on
both days), a run resumed at the day and step it reached (stand-in steps, crashes injected), and bad input
named before anything runs."""

import json
from pathlib import Path

import pytest

from torchloco import keys as K
from torchloco.data import find_runs, read_run
from torchloco.trainers import lifelong
from torchloco.trainers.lifelong import run

CONF = Path(__file__).resolve().parents[2] / "conf"
TINY = [
    "device=cpu",
    "env.num_envs=4",
    "env.episode_length=100",
    "env.camera.width=32",
    "env.camera.height=24",
    "env.randomization.enabled=false",
    "+env.terrain.first_step=0.4",
    "lifelong.collect.seconds=1.5",
    "lifelong.collect.num_workers=1",
    "lifelong.heldout.episodes=4",
    "lifelong.heldout.num_envs=4",
    "lifelong.heldout.num_workers=1",
    "cms.epochs=1",
    "cms.optim.batch_size=16",
    "data.labels.mode=time",
    "data.labels.shift=0.3",
]


def compose(run_dir, *overrides):
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return hydra_compose("config", overrides=["+stage=lifelong", f"run_dir={run_dir}", *TINY, *overrides])


def test_two_days_collect_with_the_latest_system_and_train_on_everything(lookahead_g0, tmp_path, capsys):
    cfg = compose(
        tmp_path, f"lifelong.vision_policy={lookahead_g0}", "lifelong.days=2", "lifelong.baseline=false",
        "lifelong.untrained=true",
    )  # fmt: skip
    summary = run(cfg)
    assert summary["days"] == 2 and len(summary["success_by_day"]) == 2 and summary["resumed_at"] is None
    for d in (0, 1):
        day = tmp_path / f"day_{d:02d}"
        assert {"DONE.json", "collect.json", "cms.json", "eval.json", "system.json", "vision_best.pt"} <= {
            p.name for p in day.iterdir()
        }
    # day 0 walked without vision, day 1 with day 0's system: its logs carry g_i's gamma_ahead
    col1 = json.loads((tmp_path / "day_01" / "collect.json").read_text())
    assert col1["policy"].endswith("day_00/system.json") and col1["policy_kind"] == "vision_system"
    has_gamma = {
        d: K.LATENT_GAMMA_AHEAD
        in set(read_run(find_runs(tmp_path / f"day_{d:02d}" / "logs")[0]).steps.keys(True, True))
        for d in (0, 1)
    }
    assert has_gamma == {0: False, 1: True}
    # g_2 is trained on both days' runs, through the persistent buffer
    cms1 = json.loads((tmp_path / "day_01" / "cms.json").read_text())
    runs = cms1["runs"]["train"] + cms1["runs"]["val"]
    assert any(r.startswith("day00_") for r in runs) and any(r.startswith("day01_") for r in runs)
    buffered = json.loads((tmp_path / "buffer" / "cms_runs.json").read_text())
    assert len(json.dumps(buffered)) and sorted(runs) == sorted(r["name"] for r in buffered["runs"])
    # evaluated on the held-out staircases: their own seed
    ev = json.loads((tmp_path / "day_01" / "eval.json").read_text())
    assert ev["settings"]["seed"] == 1000 and ev["policy"] == "vision_system" and ev["episodes"] == 4
    # the untrained line: a g_i of zero epochs (scored on day 0's runs) in the same system, evaluated alike
    assert json.loads((tmp_path / "untrained" / "cms.json").read_text())["best_epoch"] == 0
    untrained = json.loads((tmp_path / "untrained" / "eval.json").read_text())
    assert untrained["policy"] == "vision_system" and untrained["episodes"] == 4
    assert summary["untrained_success"] == untrained["success_rate"]
    report = json.loads((tmp_path / "days.json").read_text())
    assert [r["day"] for r in report["days"]] == [0, 1] and (tmp_path / "success_by_day.png").stat().st_size > 1000
    out = capsys.readouterr().out
    assert "[lifelong] day 0/1: collecting with pretrained:blind_stairs_g0 (no vision)" in out
    assert "[lifelong] day 1/1: held-out success" in out
    # started again: both days are done, nothing runs
    marker = (tmp_path / "day_01" / "DONE.json").stat().st_mtime_ns
    again = run(cfg)
    assert again["resumed_at"] == 2 and again["success_by_day"] == summary["success_by_day"]
    assert (tmp_path / "day_01" / "DONE.json").stat().st_mtime_ns == marker


class StandIns:
    """Stand-ins for the collect, cms and eval stages behind the lifelong steps: they count their calls and
    crash on request."""

    def __init__(self, monkeypatch):
        self.calls: list[tuple[str, int]] = []
        self.evaluated: list[str] = []  # the checkpoints evaluated, in order
        self.crash: tuple[str, int] | None = None
        monkeypatch.setattr("torchloco.trainers.collect.run", self.collect)
        monkeypatch.setattr("torchloco.trainers.cms.run", self.train)
        monkeypatch.setattr("torchloco.eval.run.run", self.evaluate)
        monkeypatch.setattr("torchloco.trainers.collect.load_deployed", lambda *a, **k: None)
        monkeypatch.setattr("torchloco.eval.system.lookahead_behind_g0", lambda *a, **k: None)
        monkeypatch.setattr("torchloco.trainers.adaptation_start.check_same_terrain_latents", lambda *a, **k: None)

    def _step(self, name, day):
        self.calls.append((name, day))
        if self.crash == (name, day):
            self.crash = None
            raise RuntimeError(f"crash in {name} of day {day}")

    def collect(self, cfg):
        c = cfg["collect"]
        out = Path(c["out_dir"])
        out.mkdir(parents=True)  # the step hands over an empty folder
        (out / "partial_run").write_text("x")
        self._step("collect", int(c["name_prefix"][3:5]))
        return {"runs": 1, "robot_seconds": 1.0, "rate": 1.0, "policy": c["policy"], "seed": cfg["seed"]}

    def train(self, cfg):
        out = Path(cfg.cms.out_dir)
        self._step("train", -1 if out.name == "untrained" else int(out.name[4:]))
        self.epochs = int(cfg.cms.epochs)
        out.mkdir(parents=True, exist_ok=True)  # as the stage's buffer makes it
        (out / "vision_best.pt").write_text("weights")
        return {
            "runs": {"train": list(cfg.data.logs), "val": []},
            "samples": {"train": 2, "val": 0},
            "val_cms_error": None,
            "train_cms_error": 0.5,
            "buffer_dir": cfg.data.buffer_dir,
        }

    def evaluate(self, cfg):
        policy = Path(cfg["eval"]["checkpoint"])
        day = -1 if policy.name != "system.json" or policy.parent.name == "untrained" else int(policy.parent.name[4:])
        self._step("evaluate", day)
        self.evaluated.append(str(policy))
        return {"success_rate": 0.5 + 0.1 * day, "episodes": 4, "by_kind": {"stairs_up": {"success_rate": 0.5}}}


def test_an_interrupted_run_resumes_at_the_day_and_step_it_reached(monkeypatch, tmp_path):
    steps = StandIns(monkeypatch)
    cfg = lambda days: compose(tmp_path, "lifelong.vision_policy=vision.pt", f"lifelong.days={days}")  # noqa: E731
    steps.crash = ("train", 1)
    with pytest.raises(RuntimeError, match="lifelong day 1 \\(train g_i\\): crash in train of day 1"):
        run(cfg(3))
    assert steps.calls == [
        ("evaluate", -1),
        ("collect", 0),
        ("train", 0),
        ("evaluate", 0),
        ("collect", 1),
        ("train", 1),
    ]
    # day 1 is not done (its marker is written last), but its collection is
    assert (tmp_path / "day_00" / "DONE.json").is_file() and not (tmp_path / "day_01" / "DONE.json").exists()
    assert (tmp_path / "day_01" / "collect.json").is_file() and lifelong.days_done(tmp_path) == 1
    steps.calls.clear()
    steps.crash = ("collect", 2)
    with pytest.raises(RuntimeError, match="crash in collect of day 2"):
        run(cfg(3))
    # the baseline and day 0 are not run again; day 1 trains on the collection it had; day 1's system walks day 2
    assert steps.calls == [("train", 1), ("evaluate", 1), ("collect", 2)]
    steps.calls.clear()
    summary = run(cfg(3))
    # a collection cut short is collected again from an empty folder
    assert steps.calls == [("collect", 2), ("train", 2), ("evaluate", 2)]
    assert summary["resumed_at"] == 2 and summary["success_by_day"] == pytest.approx([0.5, 0.6, 0.7])
    assert json.loads((tmp_path / "day_02" / "collect.json").read_text())["policy"].endswith("day_01/system.json")
    trained_on = json.loads((tmp_path / "day_02" / "cms.json").read_text())["runs"]["train"]
    assert [Path(p).parent.name for p in trained_on] == ["day_00", "day_01", "day_02"]
    # more days later: the run goes on from day 3
    steps.calls.clear()
    run(cfg(4))
    assert steps.calls == [("collect", 3), ("train", 3), ("evaluate", 3)]


def test_resuming_with_other_settings_or_a_gap_in_the_days_is_named(monkeypatch, tmp_path):
    StandIns(monkeypatch)
    run(compose(tmp_path, "lifelong.vision_policy=vision.pt", "lifelong.days=1", "lifelong.baseline=false"))
    with pytest.raises(ValueError, match=r"was started with other settings \(lifelong.heldout.seed: 1000 -> 7\)"):
        run(
            compose(
                tmp_path,
                "lifelong.vision_policy=vision.pt",
                "lifelong.days=1",
                "lifelong.baseline=false",
                "lifelong.heldout.seed=7",
            )
        )
    with pytest.raises(ValueError, match=r"lifelong.heldout.terminations: None -> 'released'"):
        run(compose(tmp_path, "lifelong.vision_policy=vision.pt", "lifelong.days=1", "lifelong.baseline=false",
                    "lifelong.heldout.terminations=released"))  # fmt: skip
    # a run recorded before heldout.terminations existed has the default: it resumes
    assert "terminations" not in json.loads((tmp_path / "lifelong.json").read_text())["lifelong"]["heldout"]
    run(compose(tmp_path, "lifelong.vision_policy=vision.pt", "lifelong.days=1", "lifelong.baseline=false"))
    (tmp_path / "day_02").mkdir()
    (tmp_path / "day_02" / "DONE.json").write_text("{}")
    with pytest.raises(ValueError, match=r"days \[0, 2\] are marked done but day 1 is not"):
        lifelong.days_done(tmp_path)


def test_bad_input_is_named_before_anything_runs(lookahead_g0, tmp_path):
    def fails(match, *overrides, exc=ValueError):
        with pytest.raises(exc, match=match):
            run(compose(tmp_path / "r", *overrides))
        assert not (tmp_path / "r").exists() or not any((tmp_path / "r").glob("day_*"))

    vp = f"lifelong.vision_policy={lookahead_g0}"
    fails("lifelong.vision_policy is not set")
    # a policy without a lookahead input cannot take a vision module
    fails(
        r"'pretrained:blind_stairs_g0' has no lookahead input: its head reads \['proprio', 'latent/z', "
        r"'latent/gamma_t'\]",
        "lifelong.vision_policy=pretrained:blind_stairs_g0",
    )
    # g_i must be trained at the camera's size, or the next day's system cannot read the frames
    fails(
        r"cms.vision is 36 x 48 \(height x width\) but env.camera renders 24 x 32",
        vp,
        "cms.vision.height=36",
        "cms.vision.width=48",
    )
    fails("env.camera is null", vp, "env.camera=null")
    fails(
        r"heldout.step_lengths \[0.3, 0.45\] share \[0.3\] with the collection's treads",
        vp,
        "lifelong.heldout.step_lengths=[0.3,0.45]",
    )
    fails(r"heldout.seed = 2 shares \[2\] with the collections \(they use seeds 0..2\)", vp, "lifelong.heldout.seed=2")
    fails(r"heldout.seed = \[1000, 1\] shares \[1\] with the collections", vp, "lifelong.heldout.seed=[1000,1]")
    for bad in ("[1000,1000]", "[]", "true"):
        fails(
            r"heldout.seed = .*; expected an integer or a list of distinct integers", vp, f"lifelong.heldout.seed={bad}"
        )
    fails(r"lifelong.collect sets \['out_dir'\], which the stage sets", vp, "+lifelong.collect.out_dir=x")
    fails(r"collect config: unknown keys \['secs'\]", vp, "+lifelong.collect.secs=3")
    fails(r"lifelong.days = 0; expected an integer >= 1", vp, "lifelong.days=0")
    # day 0's labels and the vision days' must be one gamma_t: lookahead_15cm's delta is blind_mixed's, not
    # blind_stairs's (whose g_0 labels day 0 by default)
    fails(
        r"lifelong.policy='pretrained:blind_stairs_g0' and lifelong.vision_policy='pretrained:lookahead_15cm_g0' "
        r"estimate gamma_t in two latent spaces: .*'pretrained:blind_stairs' and of 'pretrained:lookahead_15cm'",
        "lifelong.vision_policy=pretrained:lookahead_15cm_g0",
    )


def test_an_empty_collection_is_named_with_its_day(lookahead_g0, tmp_path):
    with pytest.raises(
        ValueError,
        match=r"lifelong day 0 \(collect\): the collection wrote no log: no episode ended "
        r"with a camera frame in 5 control steps of 4 robots",
    ):
        run(
            compose(
                tmp_path,
                f"lifelong.vision_policy={lookahead_g0}",
                "lifelong.baseline=false",
                "lifelong.collect.seconds=0.05",
                "+lifelong.collect.keep_partial=false",
            )
        )
    assert not (tmp_path / "day_00" / "collect.json").exists() and lifelong.days_done(tmp_path) == 0


def test_runs_whose_frames_all_lack_a_label_are_named_with_why(tmp_path):
    """A day of robots that never walk the lookahead distance gives no CMS sample: the cms step says so."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    from torchloco.data import write_native
    from torchloco.data.synthetic import make_synthetic_log
    from torchloco.trainers.cms import run as cms

    for r in range(2):  # SYNTHETIC TEST DATA
        write_native(
            make_synthetic_log(f"r{r}", seed=r, n_episodes=1, episode_s=2.0, height=24, width=32),
            tmp_path / "logs" / f"r{r}",
        )
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = hydra_compose(
            "config",
            overrides=[
                "+stage=cms",
                f"run_dir={tmp_path}",
                f"data.logs=[{tmp_path / 'logs'}]",
                "data.labels.distance=100",
                "data.val_fraction=0",
                "cms.vision.height=24",
                "cms.vision.width=32",
                "cms.vision.width_mult=0.5",
                "device=cpu",
            ],
        )
    with pytest.raises(
        ValueError,
        match=r"only 0 training samples in runs \['r0', 'r1'\]: nothing to train on; frames "
        r"dropped: \{.*'no_label': [1-9].*robots that stand still give none",
    ):
        cms(cfg)


def test_the_ceiling_is_evaluated_once_beside_the_days(monkeypatch, tmp_path):
    """lifelong.ceiling: the lookahead teacher on the held-out staircases, once (a resumed run reads its
    eval.json), in days.json and the summary beside the baseline; the days do not depend on it."""
    steps = StandIns(monkeypatch)
    monkeypatch.setattr(lifelong, "_check_ceiling", lambda source: None)
    over = ["lifelong.vision_policy=vision.pt", "lifelong.ceiling=teacher.pt"]
    summary = run(compose(tmp_path, *over, "lifelong.days=1"))
    assert [c for c in steps.calls if c[0] == "evaluate"] == [("evaluate", -1), ("evaluate", -1), ("evaluate", 0)]
    assert json.loads((tmp_path / "ceiling" / "eval.json").read_text())["success_rate"] == 0.4
    report = json.loads((tmp_path / "days.json").read_text())
    assert report["ceiling"]["success_rate"] == 0.4 and summary["ceiling_success"] == 0.4
    steps.calls.clear()
    again = run(compose(tmp_path, *over, "lifelong.days=2"))  # more days: the lines are not evaluated again
    assert steps.calls == [("collect", 1), ("train", 1), ("evaluate", 1)] and again["ceiling_success"] == 0.4
    steps.calls.clear()
    run(compose(tmp_path, "lifelong.vision_policy=vision.pt", "lifelong.days=2"))  # without it: the same run
    assert steps.calls == []
    # lifelong.perfect_vision: the vision policy on the simulator's gamma_{t+dt}, once, beside the same days
    summary = run(compose(tmp_path, *over, "lifelong.days=2", "lifelong.perfect_vision=true"))
    assert steps.calls == [("evaluate", -1)] and summary["perfect_vision_success"] == 0.4
    assert steps.evaluated[-1] == "vision.pt" and (tmp_path / "perfect_vision" / "eval.json").is_file()
    assert json.loads((tmp_path / "days.json").read_text())["perfect_vision"]["success_rate"] == 0.4


def test_a_ceiling_behind_g0_is_refused(tmp_path):
    with pytest.raises(ValueError, match="lifelong.ceiling = 'pretrained:blind_stairs_g0'.*lookahead teacher"):
        lifelong._check_ceiling("pretrained:blind_stairs_g0")
    with pytest.raises(ValueError, match="lifelong.ceiling = 'pretrained:blind_stairs'.*lookahead teacher"):
        lifelong._check_ceiling("pretrained:blind_stairs")


def test_the_untrained_line_scores_a_random_g_i_on_day_0s_data(monkeypatch, tmp_path):
    """lifelong.untrained: after the days, once, vision_policy with g_i at zero epochs on day 0's logs."""
    steps = StandIns(monkeypatch)
    over = ["lifelong.vision_policy=vision.pt", "lifelong.untrained=true", "lifelong.baseline=false"]
    summary = run(compose(tmp_path, *over, "lifelong.days=1"))
    assert steps.calls == [("collect", 0), ("train", 0), ("evaluate", 0), ("train", -1), ("evaluate", -1)]
    assert steps.epochs == 0
    assert json.loads((tmp_path / "untrained" / "cms.json").read_text())["runs"]["train"] == [
        str(tmp_path / "day_00" / "logs")
    ]
    assert summary["untrained_success"] == 0.4
    assert json.loads((tmp_path / "days.json").read_text())["untrained"]["success_rate"] == 0.4
    steps.calls.clear()
    run(compose(tmp_path, *over, "lifelong.days=1"))  # done once: not again
    assert steps.calls == []


def test_several_held_out_seeds_are_each_evaluated_and_averaged(monkeypatch):
    """heldout.seed = [a, b]: one evaluation per seed, each env on its own seed; rates averaged, counts added."""
    from torchloco.eval import run as eval_run
    from torchloco.trainers.closed_loop import HeldOut, evaluate_policy

    seen = []

    def fake_run(cfg):
        seed = cfg["seed"]
        seen.append((seed, cfg["env"]["seed"]))
        rate = {1000: 0.5, 1001: 0.75}[seed]
        return {"policy": "exported", "episodes": 4, "success_rate": rate, "success_rate_climbing": rate,
                "distance": 2.0 * rate, "by_kind": {"stairs_up": {"success_rate": rate / 2, "episodes": 2}},
                "settings": {"seed": seed, "num_envs": 4, "success_fraction": 0.99}, "seconds": 1.0}  # fmt: skip

    monkeypatch.setattr(eval_run, "run", fake_run)
    heldout = HeldOut(seed=[1000, 1001], episodes=4, num_envs=4)
    ev = evaluate_policy("p.pt", {"terrain": {}}, heldout, "cpu")
    assert seen == [(1000, 1000), (1001, 1001)]
    assert ev["success_rate"] == 0.625 and ev["distance"] == 1.25 and ev["episodes"] == 8 and ev["seconds"] == 2.0
    assert ev["by_kind"] == {"stairs_up": {"success_rate": 0.3125, "episodes": 4}} and ev["policy"] == "exported"
    assert ev["seeds"] == [1000, 1001] and [r["success_rate"] for r in ev["per_seed"]] == [0.5, 0.75]
    # what the seeds share is a setting, kept as it is; the seed itself is the list (never their mean)
    assert ev["settings"] == {"seed": [1000, 1001], "num_envs": 4, "success_fraction": 0.99}
    assert type(ev["settings"]["num_envs"]) is int
    seen.clear()
    assert "per_seed" not in evaluate_policy("p.pt", {"terrain": {}}, HeldOut(seed=1001, episodes=4), "cpu")
    assert seen == [(1001, 1001)]  # one seed: the eval stage's summary as it is


def test_heldout_rules_reach_the_evaluation():
    from torchloco.trainers.closed_loop import HeldOut

    assert HeldOut().eval_node()["terminations"] == "training"
    assert HeldOut(terminations="released").eval_node()["terminations"] == "released"
    with pytest.raises(ValueError, match=r"eval.terminations = 'paper'; expected one of \['training', 'released'\]"):
        HeldOut(terminations="paper")
