"""Native rollout logs: chunked appends, crash safety, validation errors."""

import warnings

import pytest
import torch

from torchloco import keys as K
from torchloco.data import LogFormatError, RolloutWriter, read_native, read_run, validate_log, write_native
from torchloco.data.native import COMMIT
from torchloco.data.synthetic import make_synthetic_log


@pytest.fixture(scope="module")
def log():
    return make_synthetic_log("r", seed=1, n_episodes=2, episode_s=3.0, height=8, width=12)


def test_round_trip_keeps_every_value(tmp_path, log):
    write_native(log, tmp_path / "r", chunk_steps=250)
    back = read_run(tmp_path / "r")
    assert back.meta["format"] == "native" and len(list((tmp_path / "r").glob("chunk_*"))) == 3
    assert (back.steps == log.steps).all() and (back.frames == log.frames).all()


def test_appends_continue_a_run(tmp_path, log):
    half = len(log) // 2
    fh = int((log.frames[K.RUN_TIME] < log.steps[K.RUN_TIME][half]).sum())
    with RolloutWriter(tmp_path / "r", chunk_steps=10_000) as w:
        w.append_steps(log.steps[:half])
        w.append_frames(log.frames[:fh])
    with RolloutWriter(tmp_path / "r", chunk_steps=10_000) as w:  # reopened later
        w.append_steps(log.steps[half:])
        w.append_frames(log.frames[fh:])
    back = read_native(tmp_path / "r")
    assert (back.steps == log.steps).all() and (back.frames == log.frames).all()


def test_truncated_last_chunk_reads_up_to_the_last_complete_chunk(tmp_path, log):
    run = write_native(log, tmp_path / "r", chunk_steps=200)
    chunks = sorted(run.glob("chunk_*"))
    victim = max((chunks[-1] / "steps").rglob("*.memmap"), key=lambda p: p.stat().st_size)
    with open(victim, "r+b") as f:  # a crash mid-write: the file is cut short
        f.truncate(victim.stat().st_size // 2)
    (run / ".chunk_000099.tmp").mkdir()  # and a leftover temp chunk
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        back = read_native(run)
    assert any("dropping incomplete last chunk" in str(w.message) for w in caught)
    n_complete = 200 * (len(chunks) - 1)
    assert len(back) == n_complete
    assert (back.steps == log.steps[:n_complete]).all()


def test_missing_commit_marker_in_the_middle_is_an_error(tmp_path, log):
    run = write_native(log, tmp_path / "r", chunk_steps=200)
    (sorted(run.glob("chunk_*"))[0] / COMMIT).unlink()
    with pytest.raises(LogFormatError, match="chunk_000000 is incomplete"):
        read_native(run)


def test_write_native_refuses_a_non_empty_dir(tmp_path, log):
    write_native(log, tmp_path / "r")
    with pytest.raises(FileExistsError, match="append-only"):
        write_native(log, tmp_path / "r")


def test_validation_names_the_bad_value(log):
    bad = log.steps.clone()
    bad[K.RUN_TIME][5] = bad[K.RUN_TIME][3]
    with pytest.raises(LogFormatError, match=r"step time is not strictly increasing: row 5"):
        validate_log(type(log)(bad, log.frames, name="x"))
    short = log.steps.exclude(K.LATENT_Z)
    short.set(K.LATENT_Z, torch.zeros(len(log), 7))
    with pytest.raises(LogFormatError, match=r"'latent.z' has shape .*expected \(%d, 8\)" % len(log)):
        validate_log(type(log)(short, log.frames, name="x"))
    with pytest.raises(LogFormatError, match=r"lack required columns \['latent.gamma_t'\]"):
        validate_log(type(log)(log.steps.exclude(K.LATENT_GAMMA_NOW), log.frames, name="x"))


def test_not_a_log_is_named(tmp_path):
    with pytest.raises(LogFormatError, match="is not a rollout log"):
        read_run(tmp_path)
