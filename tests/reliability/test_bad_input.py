"""Bad input, row by row (the table of docs/reliability.md#bad-input): config values, CLI flags and input
files a user can get wrong. Each row runs the real entry point in-process (a Hydra compose of the stage
and its ``run``, or a recipe's ``main``) and checks that the message names the value and what was
expected, and that nothing was written: the run's output folder stays empty and the input files are
unchanged.
"""

import csv
import importlib.util
import re
import shutil
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SMALL_MODEL = {"mu_hidden": [16], "delta_hidden": [8], "actor_hidden": [32], "critic_hidden": [32]}
BLIND = [
    "+stage=blind",
    "device=cpu",
    "run_dir={out}/run",
    "train.num_workers=1",
    "algo.num_envs=4",
    "algo.steps_per_env=8",
    "train.loggers=[]",
    "train.max_frames=32",
    "train.export=false",
]
EVAL = ["+stage=eval", "device=cpu", "eval.episodes=2", "env.episode_length=20", "eval.output={out}/eval.json"]
CMS = [
    "+stage=cms",
    "device=cpu",
    "cms.out_dir={out}/cms",
    "cms.epochs=1",
    "cms.vision.height=32",
    "cms.vision.width=32",
    "cms.vision.width_mult='0.5'",
]

# (id, entry point, arguments, what the message must contain); {out}: the run's output folder, {in}: inputs
ROWS = [
    # --- config values (Hydra overrides) ---------------------------------------------------------
    ("env.num_envs=0", "stage", BLIND + ["env.num_envs=0"], ["num_envs = 0", "expected an integer >= 1"]),
    ("env.num_envs=abc", "stage", BLIND + ["env.num_envs=abc"], ["num_envs = 'abc'", "expected an integer >= 1"]),
    (
        "env.action_delay=11",
        "stage",
        BLIND + ["env.action_delay=11"],
        ["action_delay = 11", "expected an integer in [0, 10]"],
    ),
    (
        "env.action_scale=-0.3",
        "stage",
        BLIND + ["env.action_scale=-0.3"],
        ["action_scale = -0.3", "expected a number > 0"],
    ),
    ("env.lookahead=0.01", "stage", BLIND + ["env.lookahead=0.01"], ["lookahead = 0.01", "expected >= 0.05"]),
    ("env.episode_length=1", "stage", BLIND + ["env.episode_length=1"], ["episode_length = 1", "expected >= 2"]),
    (
        "env.rewards=fancy",
        "stage",
        BLIND + ["env.rewards=fancy"],
        ["rewards = 'fancy'", "expected 'released' or 'paper'"],
    ),
    (
        "+env.velocity_filter=0",
        "stage",
        BLIND + ["+env.velocity_filter=0"],
        ["velocity_filter = 0", "expected in (0, 1]"],
    ),
    (
        "+env.terrain.mix.lava=1",
        "stage",
        BLIND + ["+env.terrain.mix.lava=1"],
        ["unknown terrain kind 'lava'", "expected one of ('flat', 'stairs_up'"],
    ),
    (
        "+env.terrain.step_height=[0.3,0.1]",
        "stage",
        BLIND + ["+env.terrain.step_height=[0.3,0.1]"],
        ["terrain.step_height = (0.3, 0.1)", "expected 0 < low <= high <= 0.5"],
    ),
    (
        "+env.commands.slow_prob=1.5",
        "stage",
        BLIND + ["+env.commands.slow_prob=1.5"],
        ["commands.slow_prob = 1.5", "expected a probability in [0, 1]"],
    ),
    (
        "env.curriculum.mode=fast",
        "stage",
        BLIND + ["env.curriculum.mode=fast"],
        ["curriculum.mode = 'fast'", "expected 'frames' or 'performance'"],
    ),
    (
        "+env.randomization.kp=[60,40]",
        "stage",
        BLIND + ["+env.randomization.kp=[60,40]"],
        ["randomization.kp = (60.0, 40.0)", "expected low <= high"],
    ),
    ("algo.lr=-1", "stage", BLIND + ["algo.lr=-1"], ["algo.lr = -1", "expected > 0"]),
    ("algo.gamma=1.5", "stage", BLIND + ["algo.gamma=1.5"], ["algo.gamma = 1.5", "expected in [0, 1]"]),
    ("algo.epochs=0", "stage", BLIND + ["algo.epochs=0"], ["algo.epochs must be >= 1, got 0"]),
    (
        "train.max_minutes=-1",
        "stage",
        BLIND + ["train.max_minutes=-1"],
        ["train.max_minutes = -1", "expected minutes >= 0"],
    ),
    (
        "train.collector=gpu",
        "stage",
        BLIND + ["train.collector=gpu"],
        ["train.collector = 'gpu'", "expected one of ('local', 'ray')"],
    ),
    (
        "train.num_workers=0",
        "stage",
        BLIND + ["train.num_workers=0"],
        ["train.num_workers = 0", "expected an integer >= 1 or 'auto'"],
    ),
    (
        "algo.num_envs=5 train.num_workers=2",
        "stage",
        BLIND + ["algo.num_envs=5", "train.num_workers=2"],
        ["num_envs = 5 does not split over 2 workers", "choose a multiple of 2"],
    ),
    (
        "eval.episodes=0",
        "stage",
        EVAL + ["eval.checkpoint={in}/small.pt", "eval.episodes=0"],
        ["eval.episodes = 0", "expected an integer >= 1"],
    ),
    # --- unknown keys, stages and devices ----------------------------------------------------------
    (
        "env.foo=1",
        "stage",
        BLIND + ["env.foo=1"],
        ["Could not override 'env.foo'", "To append to your config use +env.foo=1"],
    ),
    ("+env.foo=1", "stage", BLIND + ["+env.foo=1"], ["unknown keys ['foo']", "expected some of ['action_clip'"]),
    ("+stage=foo", "stage", ["+stage=foo"], ["Could not find 'stage/foo'", "Available options in 'stage'", "blind"]),
    ("device=tpu", "stage", BLIND + ["device=tpu"], ["device = 'tpu'", "expected 'cpu', 'cuda', 'cuda:N' or 'auto'"]),
    ("device=cuda:3", "stage", BLIND + ["device=cuda:3"], ["device = 'cuda:3'", "CUDA device(s) here; expected 'cpu'"]),
    # --- checkpoints ---------------------------------------------------------------------------------
    (
        "train.resume=<missing>",
        "stage",
        BLIND + ["train.resume={in}/nope.pt"],
        ["checkpoint '{in}/nope.pt' does not exist"],
    ),
    (
        "train.resume=<truncated>",
        "stage",
        BLIND + ["train.resume={in}/truncated.pt"],
        ["checkpoint '{in}/truncated.pt' is corrupted or not a torch file"],
    ),
    (
        "train.resume=<a text file>",
        "stage",
        BLIND + ["train.resume={in}/notes.pt"],
        ["checkpoint '{in}/notes.pt' is corrupted or not a torch file"],
    ),
    (
        "train.resume=<an export>",
        "stage",
        BLIND + ["train.resume={in}/export/policy.pt"],
        ["'{in}/export/policy.pt' is an exported (TorchScript) policy, not a checkpoint", "expected a ckpt_*.pt"],
    ),
    (
        "train.resume=<another stage>",
        "stage",
        BLIND + ["train.resume={in}/lookahead.pt"],
        ["checkpoint '{in}/lookahead.pt' is from stage 'lookahead', this run is 'blind'"],
    ),
    (
        "train.resume=<other actions>",
        "stage",
        BLIND + ["train.resume={in}/scale03.pt"],
        [
            "trained with env.action_scale=0.3",
            "this run has env.action_scale=0.45",
            "set them to the checkpoint's values",
        ],
    ),
    (
        "train.resume=<another size>",
        "stage",
        BLIND + ["train.resume={in}/small.pt"],
        ["checkpoint networks do not match this model config", "size mismatch"],
    ),
    (
        "eval.checkpoint=<missing>",
        "stage",
        EVAL + ["eval.checkpoint={in}/nope.pt"],
        ["policy '{in}/nope.pt' does not exist"],
    ),
    (
        "eval.checkpoint=<export without its layout>",
        "stage",
        EVAL + ["eval.checkpoint={in}/nolayout/policy.pt"],
        ["'{in}/nolayout/policy.pt' is a TorchScript policy but its input layout", "policy.json' is missing"],
    ),
    (
        "eval.checkpoint=<a CMS checkpoint>",
        "stage",
        EVAL + ["eval.checkpoint={in}/vision.pt"],
        [
            "checkpoint '{in}/vision.pt' is not a torchloco PPO checkpoint",
            "expected format 'torchloco.ppo'",
            "it is a CMS checkpoint of the vision module g_i",
            "inside a vision system",
        ],
    ),
    (
        "cms.finetune.checkpoint=<a PPO checkpoint>",
        "stage",
        CMS + ["data.logs=[{in}/native_ok]", "cms.finetune.checkpoint={in}/small.pt"],
        ["{in}/small.pt is not a CMS vision checkpoint", "expected format"],
    ),
    (
        "cms.finetune.checkpoint=<corrupt>",
        "stage",
        CMS + ["data.logs=[{in}/native_ok]", "cms.finetune.checkpoint={in}/truncated_vision.pt"],
        ["CMS checkpoint '{in}/truncated_vision.pt' is corrupted or not a torch file"],
    ),
    (
        "cms.epochs=-1",
        "stage",
        CMS + ["data.logs=[{in}/native_ok]", "data.val_fraction=0", "cms.epochs=-1"],
        ["cms.epochs = -1; expected an integer >= 0"],
    ),
    (
        "cms.epochs=2.5",
        "stage",
        CMS + ["data.logs=[{in}/native_ok]", "data.val_fraction=0", "cms.epochs=2.5"],
        ["cms.epochs = 2.5; expected an integer >= 0"],
    ),
    # --- logs and data sets --------------------------------------------------------------------------
    ("data.logs=[] (no data)", "stage", CMS, ["no logs given", "set data.logs=[DIR, ...]"]),
    ("data.logs=[<missing>]", "stage", CMS + ["data.logs=[{in}/nope]"], ["log path {in}/nope does not exist"]),
    (
        "data.logs=[<empty folder>]",
        "stage",
        CMS + ["data.logs=[{in}/empty]"],
        ["{in}/empty holds no rollout log", "no log.json or proprioception.csv"],
    ),
    (
        "data.logs=[<native log, column missing>]",
        "stage",
        CMS + ["data.logs=[{in}/native_no_latent]"],
        ["{in}/native_no_latent/run: log 'run': steps lack required columns ['latent.z']"],
    ),
    (
        "data.logs=[<authors' log, column missing>]",
        "stage",
        CMS + ["data.logs=[{in}/authors_no_rpy]"],
        ["authors_no_rpy/proprioception.csv: missing columns ['rpy_1']"],
    ),
    (
        "data.logs=[<authors' log, image missing>]",
        "stage",
        CMS + ["data.logs=[{in}/authors_no_image]"],
        ["images named by frame_counter", "img/frame_00000003.jpg"],
    ),
    # --- CLI flags ----------------------------------------------------------------------------------
    (
        "evaluate.py --terrain lava",
        "evaluate",
        ["--checkpoint", "{in}/small.pt", "--terrain", "lava"],
        ["argument --terrain: invalid choice: 'lava'", "choose from"],
    ),
    (
        "evaluate.py --episodes many",
        "evaluate",
        ["--checkpoint", "{in}/small.pt", "--episodes", "many"],
        ["argument --episodes: invalid int value: 'many'"],
    ),
    (
        "evaluate.py --checkpoint <missing>",
        "evaluate",
        ["--checkpoint", "{in}/nope.pt"],
        ["evaluate.py: policy '{in}/nope.pt' does not exist"],
    ),
    (
        "export.py --output <existing file>",
        "export",
        ["--checkpoint", "{in}/small.pt", "--output", "{in}/notes.pt"],
        ["'{in}/notes.pt' exists; pass overwrite=True (--force) to replace it"],
    ),
    (
        "export.py --output <a file> with several checkpoints",
        "export",
        ["--checkpoint", "{in}/small.pt", "{in}/scale03.pt", "--output", "{in}/notes.pt"],
        ["--output '{in}/notes.pt' is a file; with several checkpoints it must be a folder"],
    ),
    (
        "export.py --checkpoint <an export>",
        "export",
        ["--checkpoint", "{in}/export/policy.pt", "--output", "{out}/p.pt"],
        ["'{in}/export/policy.pt' is already an exported policy; export a PPO checkpoint (ckpt_*.pt)"],
    ),
]


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """Every input file the rows name, made once; the rows must leave them as they are."""
    from helpers.checkpoints import save_small_checkpoint
    from tensordict import TensorDict

    from torchloco import keys as K
    from torchloco.checkpoint import save_checkpoint
    from torchloco.data import write_authors
    from torchloco.data.authors import CSV_NAME
    from torchloco.data.native import RolloutWriter, write_native
    from torchloco.data.samples import SampleConfig
    from torchloco.data.synthetic import make_synthetic_log
    from torchloco.deploy.export import export_policy
    from torchloco.modules import make_models
    from torchloco.modules.vision import checkpoint_state, make_vision_predictor

    d = tmp_path_factory.mktemp("inputs")
    models = make_models(SMALL_MODEL)
    small = save_small_checkpoint(d / "small.pt", models, SMALL_MODEL)
    save_small_checkpoint(d / "lookahead.pt", models, SMALL_MODEL, stage="lookahead")
    save_small_checkpoint(
        d / "scale03.pt", models, SMALL_MODEL, actuation={"action_scale": 0.3, "action_clip": 1.0, "action_delay": 2}
    )
    raw = small.read_bytes()
    (d / "truncated.pt").write_bytes(raw[: len(raw) // 2])
    (d / "notes.pt").write_text("my notes, not a checkpoint\n")
    export_policy(models.policy, d / "export" / "policy.pt")
    (d / "nolayout").mkdir()
    shutil.copy(d / "export" / "policy.pt", d / "nolayout" / "policy.pt")
    vision = make_vision_predictor("0.5", 32, 32, 50, target_names=["gamma_now"])
    save_checkpoint(d / "vision.pt", checkpoint_state(vision, SampleConfig(height=32, width=32)))
    raw = (d / "vision.pt").read_bytes()
    (d / "truncated_vision.pt").write_bytes(raw[: len(raw) // 3])
    (d / "empty").mkdir()
    log = make_synthetic_log("run", seed=0, n_episodes=1, episode_s=3.0, height=20, width=24)
    write_native(log, d / "native_ok" / "run")
    with RolloutWriter(d / "native_no_latent" / "run", "gray") as w:
        w.append_frames(log.frames)
        w.append_steps(
            TensorDict({k: v for k, v in log.steps.items(True, True) if k != K.LATENT_Z}, log.steps.batch_size)
        )
    for name in ("authors_no_rpy", "authors_no_image"):
        write_authors(log, d / name)
    rows = list(csv.reader(open(d / "authors_no_rpy" / CSV_NAME)))
    drop = rows[0].index("rpy_1")
    with open(d / "authors_no_rpy" / CSV_NAME, "w", newline="") as f:
        csv.writer(f).writerows([r[:drop] + r[drop + 1 :] for r in rows])
    (d / "authors_no_image" / "img" / "frame_00000003.jpg").unlink()
    return d


def _snapshot(root: Path) -> dict:
    return {p: (p.stat().st_size, p.stat().st_mtime_ns) for p in root.rglob("*")}


def _recipe(name: str):
    spec = importlib.util.spec_from_file_location(f"recipe_{name}", REPO / "recipes" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _message(entry: str, args: list[str], capsys) -> str:
    """Run the entry point; return the error it gives (the exception's text, or what a recipe printed)."""
    if entry == "stage":
        from hydra import compose, initialize_config_dir

        from torchloco.trainers import get_stage

        try:
            with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
                cfg = compose("config", overrides=args)
            get_stage(cfg.stage)(cfg)
        except Exception as err:  # noqa: BLE001 - the message is what is tested
            return f"{type(err).__name__}: {err}"
        raise AssertionError(f"no error for {args}")
    try:
        code = _recipe(entry).main(args)
    except SystemExit as err:
        code = err.code
    assert code not in (0, None), f"{entry} {args} succeeded"
    return (code if isinstance(code, str) else "") + capsys.readouterr().err


@pytest.mark.parametrize("row", ROWS, ids=[r[0] for r in ROWS])
def test_bad_input_is_named_and_writes_nothing(row, inputs, tmp_path, monkeypatch, capsys):
    name, entry, args, expect = row
    out = tmp_path / "out"
    out.mkdir()
    monkeypatch.chdir(out)  # anything written relative to the working directory lands here too
    fill = {"in": str(inputs), "out": str(out)}
    args = [a.format(**fill) for a in args]
    before = _snapshot(inputs)
    msg = _message(entry, args, capsys)
    shown = msg if entry == "stage" else msg.strip().splitlines()[-1]  # argparse: the error after the usage
    print(f"ROW {name} :: {' '.join(shown.split())[:400]}")  # for the table in docs/reliability.md
    for text in expect:
        assert text.format(**fill) in msg, f"{name}: {text.format(**fill)!r} not in the message:\n{msg}"
    assert sorted(out.rglob("*")) == [], f"{name} wrote {sorted(out.rglob('*'))}"
    assert _snapshot(inputs) == before, f"{name} changed its input files"


def test_docs_table_has_every_row():
    text = (REPO / "docs" / "reliability.md").read_text()
    table = set(re.findall(r"^\| `([^`]+)` \|", text, flags=re.M))
    missing = [r[0] for r in ROWS if r[0] not in table]
    assert not missing, f"rows of this test missing from docs/reliability.md's table: {missing}"
    assert len(ROWS) >= 30 and len(set(r[0] for r in ROWS)) == len(ROWS)


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q"]))
