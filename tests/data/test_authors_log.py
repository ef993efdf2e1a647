"""The authors' real-robot format: round trip, counter matching, clear errors."""

import csv
import os

import cv2
import numpy as np
import pytest
import torch

from torchloco import keys as K
from torchloco.data import LogFormatError, detect_format, find_runs, read_authors, read_run, write_authors
from torchloco.data.authors import COLUMNS, CSV_NAME
from torchloco.data.synthetic import make_synthetic_log


@pytest.fixture(scope="module")
def log():
    return make_synthetic_log("rollout_23-01-01_00-00-00", seed=2, n_episodes=1, episode_s=2.0, height=24, width=32, with_velocity=False)


def test_round_trip_keeps_every_value(tmp_path, log):
    run = write_authors(log, tmp_path / log.name)
    assert detect_format(run) == "authors" and len(COLUMNS) == 89
    back = read_run(run)
    assert back.meta["format"] == "authors"
    for key in log.steps.keys(True, True):  # CSV values exactly (floats are written with repr)
        assert torch.equal(back.steps[key], log.steps[key]), key
    assert torch.equal(back.frames[K.CAMERA_COUNTER], log.frames[K.CAMERA_COUNTER])
    assert torch.equal(back.frames[K.RUN_TIME], log.frames[K.RUN_TIME])
    err = (back.frames[K.CAMERA_GRAY].float() - log.frames[K.CAMERA_GRAY].float()).abs()
    assert err.mean() < 4.0  # JPEG is lossy


def test_frames_are_matched_by_counter_not_file_order(tmp_path, log):
    run = write_authors(log, tmp_path / log.name)
    img = run / "img"
    counters = log.frames[K.CAMERA_COUNTER].tolist()
    names = [1000 + 7 * c for c in counters]  # renumbered: gaps, not starting at 0
    for p in img.iterdir():
        p.unlink()
    # written in shuffled order, each image flat with a value telling its place in time
    for k in np.random.default_rng(0).permutation(len(names)):
        cv2.imwrite(str(img / f"frame_{names[k]:08d}.jpg"), np.full((24, 32), 10 * k % 250, np.uint8))
    rows = list(csv.reader(open(run / CSV_NAME)))
    fc = rows[0].index("frame_counter")
    for r in rows[1:]:
        r[fc] = str(1000 + 7 * int(r[fc]))
    with open(run / CSV_NAME, "w", newline="") as f:
        csv.writer(f).writerows(rows)
    back = read_authors(run)
    assert back.frames[K.CAMERA_COUNTER].tolist() == names
    means = back.frames[K.CAMERA_GRAY].float().mean((1, 2))
    assert torch.allclose(means, torch.tensor([10.0 * k % 250 for k in range(len(names))]), atol=2.0)


def test_missing_columns_images_and_bad_time_are_named(tmp_path, log):
    run = write_authors(log, tmp_path / "a")
    rows = list(csv.reader(open(run / CSV_NAME)))
    # a missing column
    drop = rows[0].index("rpy_1")
    with open(run / CSV_NAME, "w", newline="") as f:
        csv.writer(f).writerows([r[:drop] + r[drop + 1 :] for r in rows])
    with pytest.raises(LogFormatError, match=r"missing columns \['rpy_1'\]"):
        read_authors(run)
    # non-monotonic time
    bad = [list(r) for r in rows]
    bad[4][0] = bad[2][0]
    with open(run / CSV_NAME, "w", newline="") as f:
        csv.writer(f).writerows(bad)
    with pytest.raises(LogFormatError, match=r"time_from_start is not strictly increasing: row 3"):
        read_authors(run)
    # a missing image
    with open(run / CSV_NAME, "w", newline="") as f:
        csv.writer(f).writerows(rows)
    os.remove(run / "img" / "frame_00000003.jpg")
    with pytest.raises(LogFormatError, match=r"1 of \d+ frames .* missing .*frame_00000003.jpg"):
        read_authors(run)
    with pytest.raises(LogFormatError, match="holds no rollout log"):
        find_runs([tmp_path / "a" / "img"])
    with pytest.raises(FileNotFoundError, match="does not exist"):
        find_runs([tmp_path / "nope"])
