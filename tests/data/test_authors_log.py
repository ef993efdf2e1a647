"""The authors' released logger format: its exact header, its counters, its images, clear errors."""

import csv

import cv2
import numpy as np
import pytest
import torch

from torchloco import keys as K
from torchloco.data import (
    CMSBuffer,
    LogFormatError,
    SampleConfig,
    detect_format,
    find_runs,
    read_authors,
    read_run,
    write_authors,
)
from torchloco.data.authors import CSV_NAME, LOG_EXTRA
from torchloco.data.synthetic import make_synthetic_log


def spec_header(z_dim=10, n_g1=1):
    """The released logger's header, written out from the format's description (not from the writer)."""
    head = ["time_from_start", "rpy_0", "rpy_1"]
    for group, width in [("joint_angles", 12), ("joint_vel", 12), ("torque", 12), ("last_action", 12),
                         ("foot_force", 4), ("command", 4), ("prop_latent", z_dim),
                         ("control_latent", z_dim + n_g1 - 1), ("imu_g", 3), ("imu_a", 3)]:  # fmt: skip
        head += [f"{group}_{i}" for i in range(width)]
    return head + ["fall_prob", "frame_counter", "depth_frame_counter", "front_frame_counter"]


H, W = 12, 21  # a small stand-in for the released 240 x 424 colour stream


def log_like_the_robot(run, n=300, z_dim=10, n_g1=1, first_image_row=5, columns=None):
    """A run as the released logger writes it: "%.8f" values, "\\n" line ends, and counters that start at
    0 and are incremented before each image is written (colour at 15 Hz, depth 30 Hz, front 10 Hz from
    row ``first_image_row``). Each image is flat, its value telling its counter."""
    header = columns or spec_header(z_dim, n_g1)
    (run / "img").mkdir(parents=True)
    rng = np.random.default_rng(0)
    counters = {"frame_counter": 0, "depth_frame_counter": 0, "front_frame_counter": 0}
    every = {"frame_counter": 7, "depth_frame_counter": 3, "front_frame_counter": 10}
    rows = []
    for i in range(n):
        for c, k in every.items():
            if i >= first_image_row and (i - first_image_row) % k == 0:
                counters[c] += 1
                v = counters[c]
                if c == "frame_counter":
                    cv2.imwrite(
                        str(run / "img" / f"frame_{v:08d}.jpg"), np.full((H, W, 3), (v * 10 % 250, 0, 0), np.uint8)
                    )
                elif c == "depth_frame_counter":
                    cv2.imwrite(str(run / "img" / f"depth_{v:08d}.tiff"), np.full((H, W), 100 * v, np.uint16))
                else:
                    cv2.imwrite(str(run / "img" / f"front_frame_{v:08d}.jpg"), np.full((H, W, 3), 200, np.uint8))
        row = {name: rng.normal() for name in header}
        row["time_from_start"] = 1.5 + 0.01 * i
        row.update(counters)
        rows.append(",".join(str(row[c]) if c in counters else f"{row[c]:.8f}" for c in header))
    (run / CSV_NAME).write_text(",".join(header) + "\n" + "".join(r + "\n" for r in rows))
    return run


def _lines(run):
    return (run / CSV_NAME).read_text().splitlines()


def test_a_released_log_is_read_and_fills_the_cms_buffer(tmp_path):
    run = log_like_the_robot(tmp_path / "rollout_23-05-01_10-00-00")
    assert not (run / "img" / "frame_00000000.jpg").exists()
    log = read_run(run)
    assert log.meta["format"] == "authors" and log.meta["z_dim"] == 10 and log.meta["n_g1"] == 1
    assert log.meta["columns"]["prop_latent"] == [f"prop_latent_{i}" for i in range(10)]
    assert log.meta["columns"]["ignored"] == [] and log.meta["dropped_row"] is None
    counter = log.steps[K.CAMERA_COUNTER]
    assert len(log) == 300 and (counter[:5] == -1).all() and counter[5] == 0  # rows before the first image: no frame
    assert log.steps[(*LOG_EXTRA, "frame_counter")][:6].tolist() == [0, 0, 0, 0, 0, 1]  # the file's counters kept
    f = log.frames
    assert f[K.CAMERA_COUNTER].tolist() == list(range(len(f[K.CAMERA_COUNTER]))) and f.batch_size[0] == 43
    assert f[K.RUN_TIME][0].item() == pytest.approx(1.5 + 0.05) and f[K.CAMERA_GRAY].shape[1:] == (H, W)
    # colour BGR read as grey: blue 10 * counter gives grey ~0.114 * that
    grey = f[K.CAMERA_GRAY].float().mean((1, 2))
    assert torch.allclose(grey, 0.114 * torch.tensor([(c + 1) * 10 % 250 for c in range(43)]).float(), atol=2.0)
    buf = CMSBuffer(5000, SampleConfig(height=8, width=8, history=20), scratch_dir=tmp_path / "buf")
    info = buf.add_run(log)
    assert info["samples"] > 0 and info["labels"]["mode"] == "time"
    assert buf.get(buf.indices())[K.FRAMES].shape[1:] == (3, 8, 8)


def test_depth_and_front_images_are_found_by_their_counters(tmp_path):
    run = log_like_the_robot(tmp_path / "r")
    depth = read_authors(run, camera="depth", depth_scale=0.01)
    assert depth.frame_kind == "depth" and depth.meta["depth_scale"] == 0.01
    d = depth.frames[K.CAMERA_DEPTH_U8]
    assert d.shape[0] == 99 and d.shape[1:] == (H, W)
    assert d[:, 0, 0].tolist() == [min(255, 10 * (c + 1)) for c in range(99)]  # 100 mm per counter, 1 cm per unit
    assert depth.frames[K.RUN_TIME][1].item() == pytest.approx(1.5 + 0.08)
    front = read_authors(run, camera="front")
    assert front.frames.batch_size[0] == 30 and (front.frames[K.CAMERA_GRAY].float().mean() - 200).abs() < 2
    assert torch.equal(depth.steps[K.LATENT_Z], front.steps[K.LATENT_Z])
    (run / "img" / "depth_00000007.tiff").unlink()
    with pytest.raises(LogFormatError, match=r"depth_frame_counter .*depth_00000007\.tiff"):
        read_authors(run, camera="depth")
    read_authors(run)  # the colour stream does not need the depth images


def test_a_missing_image_named_by_a_counter_above_zero_is_an_error_naming_it(tmp_path):
    run = log_like_the_robot(tmp_path / "r")
    (run / "img" / "frame_00000003.jpg").unlink()
    with pytest.raises(LogFormatError, match=r"1 of 43 images named by frame_counter .*img/frame_00000003\.jpg"):
        read_authors(run)


def test_time_that_does_not_increase_names_the_row(tmp_path):
    run = log_like_the_robot(tmp_path / "r")
    lines = _lines(run)
    cells = lines[41].split(",")
    cells[0] = lines[40].split(",")[0]  # data row 40 repeats the time of row 39
    lines[41] = ",".join(cells)
    (run / CSV_NAME).write_text("\n".join(lines) + "\n")
    with pytest.raises(LogFormatError, match=r"\.csv: time_from_start does not increase at line 42 \(data row 40\)"):
        read_authors(run)


@pytest.mark.parametrize("cut", ["short", "no_line_end"])
def test_a_truncated_last_row_is_dropped_with_a_warning(tmp_path, cut):
    run = log_like_the_robot(tmp_path / "r", n=60)
    text = (run / CSV_NAME).read_text()
    last = text.splitlines()[-1]
    # a crash mid-row: cut inside a value, or just before the line end
    text = text[: len(text) - len(last) // 2] if cut == "short" else text[:-1]
    (run / CSV_NAME).write_text(text)
    with pytest.warns(UserWarning, match=r"proprioception\.csv: dropping the truncated last row, line 61"):
        log = read_authors(run)
    assert len(log) == 59 and log.meta["dropped_row"].startswith("line 61")


def test_a_short_row_before_the_last_is_an_error_naming_its_line(tmp_path):
    run = log_like_the_robot(tmp_path / "r", n=60)
    lines = _lines(run)
    lines[10] = lines[10].rsplit(",", 3)[0]
    (run / CSV_NAME).write_text("\n".join(lines) + "\n")
    with pytest.raises(LogFormatError, match=r"line 11 has 86 values, the header has 89"):
        read_authors(run)


@pytest.mark.parametrize("z_dim, n_g1", [(9, 1), (12, 3)])
def test_latent_columns_of_another_configuration_are_read_by_name(tmp_path, z_dim, n_g1):
    header = spec_header(z_dim, n_g1)
    shuffled = [header[i] for i in np.random.default_rng(1).permutation(len(header))]
    run = log_like_the_robot(tmp_path / "r", n=60, columns=shuffled)
    if z_dim > 10:  # columns past the 10 of [z, gamma_t, gamma_ahead] are kept, with a word about it
        with pytest.warns(UserWarning, match="12 prop_latent columns"):
            log = read_authors(run)
    else:
        log = read_authors(run)
    m = log.meta
    assert (m["z_dim"], m["n_g1"]) == (z_dim, n_g1)
    assert m["columns"]["control_latent"] == [f"control_latent_{i}" for i in range(z_dim + n_g1 - 1)]
    rows = list(csv.DictReader(open(run / CSV_NAME)))
    prop = torch.tensor([[float(r[f"prop_latent_{i}"]) for i in range(z_dim)] for r in rows])
    assert torch.allclose(log.steps[(*LOG_EXTRA, "prop_latent")], prop)
    assert torch.allclose(log.steps[K.LATENT_Z], prop[:, :8]) and torch.allclose(
        log.steps[K.LATENT_GAMMA_NOW], prop[:, 8:9]
    )
    assert (K.LATENT_GAMMA_AHEAD in log.steps.keys(True, True)) == (z_dim >= 10)
    out = write_authors(log, tmp_path / "again")  # the run's own configuration is written back
    assert _lines(out)[0] == ",".join(header)


def test_the_writer_writes_exactly_the_released_header(tmp_path):
    log = make_synthetic_log("rollout_1", seed=2, n_episodes=1, episode_s=1.0, height=12, width=16, with_velocity=False)
    run = write_authors(log, tmp_path / log.name)
    text = (run / CSV_NAME).read_text()
    assert text.split("\n", 1)[0] == ",".join(spec_header()) and len(spec_header()) == 89
    assert "\r" not in text and text.endswith("\n")
    first = next(csv.DictReader(open(run / CSV_NAME)))
    assert first["frame_counter"] == "1" and first["depth_frame_counter"] == first["front_frame_counter"] == "0"
    assert (run / "img" / "frame_00000001.jpg").is_file() and not (run / "img" / "frame_00000000.jpg").exists()
    wider = write_authors(log, tmp_path / "wider", z_dim=12, n_g1=3)
    assert _lines(wider)[0] == ",".join(spec_header(12, 3))


def test_round_trip_keeps_every_value(tmp_path):
    log = make_synthetic_log("rollout_2", seed=2, n_episodes=1, episode_s=2.0, height=24, width=32, with_velocity=False)
    run = write_authors(log, tmp_path / log.name)
    assert detect_format(run) == "authors"
    back = read_run(run)
    for key in log.steps.keys(True, True):  # CSV values exactly (floats are written with repr)
        assert torch.equal(back.steps[key], log.steps[key]), key
    assert torch.equal(back.frames[K.CAMERA_COUNTER], log.frames[K.CAMERA_COUNTER])
    assert torch.equal(back.frames[K.RUN_TIME], log.frames[K.RUN_TIME])
    err = (back.frames[K.CAMERA_GRAY].float() - log.frames[K.CAMERA_GRAY].float()).abs()
    assert err.mean() < 4.0  # JPEG is lossy
    again = read_run(write_authors(back, tmp_path / "again"))
    for key in back.steps.keys(True, True):
        assert torch.equal(again.steps[key], back.steps[key]), key


def test_depth_logs_round_trip_as_millimetre_tiffs(tmp_path):
    log = make_synthetic_log("d", seed=3, n_episodes=1, episode_s=1.0, height=12, width=16, with_velocity=False)
    log.frames.rename_key_(K.CAMERA_GRAY, K.CAMERA_DEPTH_U8)
    log.frame_kind, log.meta["depth_scale"] = "depth", 0.005
    run = write_authors(log, tmp_path / "d")
    mm = cv2.imread(str(run / "img" / "depth_00000001.tiff"), cv2.IMREAD_UNCHANGED)
    assert mm.dtype == np.uint16 and np.array_equal(mm, log.frames[K.CAMERA_DEPTH_U8][0].numpy() * 5)
    back = read_authors(run, camera="depth", depth_scale=0.005)
    assert torch.equal(back.frames[K.CAMERA_DEPTH_U8], log.frames[K.CAMERA_DEPTH_U8])


def test_frames_are_matched_by_counter_not_file_order(tmp_path):
    log = make_synthetic_log("r", seed=2, n_episodes=1, episode_s=2.0, height=24, width=32, with_velocity=False)
    run = write_authors(log, tmp_path / log.name)
    img = run / "img"
    n = log.frames.batch_size[0]
    names = [1000 + 7 * c for c in range(n)]  # renumbered: gaps, not starting at 1
    for p in img.iterdir():
        p.unlink()
    # written in shuffled order, each image flat with a value telling its place in time
    for k in np.random.default_rng(0).permutation(n):
        cv2.imwrite(str(img / f"frame_{names[k]:08d}.jpg"), np.full((24, 32), 10 * k % 250, np.uint8))
    rows = list(csv.reader(open(run / CSV_NAME)))
    fc = rows[0].index("frame_counter")
    for r in rows[1:]:
        r[fc] = str(1000 + 7 * (int(r[fc]) - 1))
    with open(run / CSV_NAME, "w", newline="") as f:
        csv.writer(f, lineterminator="\n").writerows(rows)
    back = read_authors(run)
    assert back.frames[K.CAMERA_COUNTER].tolist() == [c - 1 for c in names]  # 0-based: the file's counter - 1
    means = back.frames[K.CAMERA_GRAY].float().mean((1, 2))
    assert torch.allclose(means, torch.tensor([10.0 * k % 250 for k in range(n)]), atol=2.0)


def test_logs_of_earlier_torchloco_versions_are_still_read(tmp_path):
    # joint_angle_i columns, and counters from 0 naming frame_00000000.jpg
    log = make_synthetic_log("old", seed=4, n_episodes=1, episode_s=1.0, height=12, width=16, with_velocity=False)
    run = write_authors(log, tmp_path / "old")
    rows = list(csv.reader(open(run / CSV_NAME)))
    rows[0] = [c.replace("joint_angles_", "joint_angle_") for c in rows[0]]
    fc = rows[0].index("frame_counter")
    for r in rows[1:]:
        r[fc] = str(int(r[fc]) - 1)
    with open(run / CSV_NAME, "w", newline="") as f:
        csv.writer(f).writerows(rows)
    for p in sorted((run / "img").iterdir()):
        p.rename(p.with_name(f"frame_{int(p.stem[6:]) - 1:08d}.jpg"))
    back = read_authors(run)
    assert back.meta["counter_offset"] == 0
    assert torch.equal(back.frames[K.CAMERA_COUNTER], log.frames[K.CAMERA_COUNTER])
    assert torch.equal(back.steps[K.CAMERA_COUNTER], log.steps[K.CAMERA_COUNTER])


def test_missing_columns_and_bad_paths_are_named(tmp_path):
    run = log_like_the_robot(tmp_path / "a", n=30)
    rows = list(csv.reader(open(run / CSV_NAME)))
    drop = rows[0].index("rpy_1")
    with open(run / CSV_NAME, "w", newline="") as f:
        csv.writer(f).writerows([r[:drop] + r[drop + 1 :] for r in rows])
    with pytest.raises(LogFormatError, match=r"missing columns \['rpy_1'\]"):
        read_authors(run)
    gap = rows[0].index("prop_latent_4")
    with open(run / CSV_NAME, "w", newline="") as f:
        csv.writer(f).writerows([r[:gap] + r[gap + 1 :] for r in rows])
    with pytest.raises(LogFormatError, match=r"column prop_latent_4 is missing"):
        read_authors(run)
    bad = [list(r) for r in rows]
    bad[7][rows[0].index("torque_3")] = "x"
    with open(run / CSV_NAME, "w", newline="") as f:
        csv.writer(f).writerows(bad)
    with pytest.raises(LogFormatError, match=r"line 8, column 'torque_3': 'x' is not a number"):
        read_authors(run)
    with pytest.raises(LogFormatError, match="holds no rollout log"):
        find_runs([tmp_path / "a" / "img"])
    with pytest.raises(FileNotFoundError, match="does not exist"):
        find_runs([tmp_path / "nope"])
