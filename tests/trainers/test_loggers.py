"""Every stage writes its scalars through trainers/loggers.py: finite numbers only, one folder per kind."""

import math

from torchloco.trainers.loggers import log_scalars, make_loggers


class Recorder:
    def __init__(self):
        self.calls = []

    def log_scalar(self, name, value, step):
        self.calls.append((name, value, step))


def test_only_finite_numbers_reach_the_loggers():
    a, b = Recorder(), Recorder()
    log_scalars([a, b], {"loss": 0.5, "frames": 7, "lr": math.nan, "bad": math.inf, "note": "x", "ids": [1]}, step=3)
    assert a.calls == b.calls == [("loss", 0.5, 3), ("frames", 7.0, 3)]


def test_csv_loggers_write_under_their_name(tmp_path):
    (csv,) = make_loggers(tmp_path, ["csv"], name="cms")
    log_scalars([csv], {"val_cms_error": 0.25}, step=1)
    written = list((tmp_path / "cms").rglob("*.csv"))
    assert [p.stem for p in written] == ["val_cms_error"]
    log_scalars(make_loggers(tmp_path, ["csv"]), {"loss": 1.0}, step=1)
    assert [p.stem for p in (tmp_path / "csv").rglob("*.csv")] == ["loss"]
