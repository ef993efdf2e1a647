"""The CMS buffer: filling run by run, persistence, stats, capacity."""

import pytest
import torch

from torchloco import keys as K
from torchloco.data import CMSBuffer, SampleConfig
from torchloco.data.synthetic import make_synthetic_log

CFG = SampleConfig(height=16, width=16, history=20)


def _log(i):
    return make_synthetic_log(f"run{i}", seed=i, n_episodes=2, episode_s=3.0, height=20, width=24)


def test_buffer_grows_run_by_run_and_persists(tmp_path):
    buf = CMSBuffer(2000, CFG, scratch_dir=tmp_path / "s1")
    info = buf.add_run(_log(0))
    assert info["labels"]["mode"] == "distance" and info["samples"] == len(buf) > 0
    buf.dumps(tmp_path / "dump")
    later = CMSBuffer.loads(tmp_path / "dump", scratch_dir=tmp_path / "s2")  # the next day
    assert len(later) == len(buf) and later.run_names == ["run0"]
    later.add_run(_log(1))
    later.dumps(tmp_path / "dump")
    again = CMSBuffer.loads(tmp_path / "dump", scratch_dir=tmp_path / "s3", capacity=5000)
    assert again.capacity == 5000 and again.run_names == ["run0", "run1"]
    i0, i1 = again.indices(["run0"]), again.indices(["run1"])
    assert len(i0) == info["samples"] and len(i0) + len(i1) == len(again)
    a, b = buf.get(i0[:5]), again.get(i0[:5])
    for key in (K.FRAMES, K.IMU_HISTORY, K.CMS_LABEL):
        assert torch.equal(a[key], b[key])
    assert (again.get(i1)[K.CMS_RUN] == 1).all()
    s = again.get(i0)
    assert s[K.FRAMES].shape[1:] == (3, 16, 16) and s[K.FRAMES].dtype == torch.uint8
    assert s[K.IMU_HISTORY].shape[1:] == (20, 6) and s[K.CMS_LABEL].shape[1:] == (10,)
    mean, std = again.label_stats(["run0"])
    assert torch.allclose(mean, s[K.CMS_LABEL].mean(0), atol=1e-5)


def test_buffer_refuses_duplicates_overflow_and_other_settings(tmp_path):
    buf = CMSBuffer(50, CFG, scratch_dir=tmp_path / "s")
    with pytest.raises(ValueError, match="over the buffer capacity 50"):
        buf.add_run(_log(0))
    buf = CMSBuffer(5000, CFG, scratch_dir=tmp_path / "s2")
    buf.add_run(_log(0))
    with pytest.raises(ValueError, match="'run0' is already in the CMS buffer"):
        buf.add_run(_log(0))
    with pytest.raises(KeyError, match="'nope'"):
        buf.indices(["nope"])
    with pytest.raises(ValueError, match="height"):
        buf.check_config(SampleConfig(height=32, width=16, history=20))


def test_default_scratch_is_removed_with_the_buffer(tmp_path, monkeypatch):
    # A buffer without a scratch_dir (and the re-homing copy in loads) used to leave its memmaps
    # in the temp dir for good.
    import gc
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    buf = CMSBuffer(2000, CFG)
    buf.add_run(_log(0))
    buf.dumps(tmp_path / "dump")
    again = CMSBuffer.loads(tmp_path / "dump", capacity=3000)  # re-homes through a smaller buffer
    assert len(again) == len(buf)
    del buf, again
    gc.collect()
    assert list((tmp_path / "tmp").iterdir()) == []


def test_a_given_scratch_is_kept_unless_the_buffer_is_told_to_remove_it(tmp_path):
    import gc

    kept, owned = tmp_path / "kept", tmp_path / "owned"
    kept.mkdir(), owned.mkdir()
    a = CMSBuffer(2000, CFG, scratch_dir=kept)
    b = CMSBuffer(2000, CFG, scratch_dir=owned, remove_scratch=True)
    a.add_run(_log(0)), b.add_run(_log(0))
    del a, b
    gc.collect()
    assert list(kept.iterdir()) and not owned.exists()
