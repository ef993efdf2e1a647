"""The run recorder's writer process: what it commits survives the control process's crash, its own
death is reported at the next tick, Ctrl-C does not cost the last rows, and a user's script without a
``__main__`` guard can record (the writer is a fresh interpreter, not a re-run of the script)."""

import os
import resource
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from torchloco.data.io import read_run
from torchloco.deploy.control import TickResult
from torchloco.deploy.interface import RobotState
from torchloco.deploy.recorder import RunRecorder


def _tick(i: int):
    state = RobotState(time=0.01 * i, roll_pitch=np.zeros(2), joint_q=np.full(12, 0.1 * i), joint_qd=np.zeros(12))
    out = TickResult(
        joint_targets=np.zeros(12),
        action=np.full(12, float(i), np.float32),
        proprio=np.zeros(42, np.float32),
        z=np.full(8, float(i), np.float32),
        gamma_now=np.zeros(1, np.float32),
        gamma_ahead=None,
    )
    return state, out, np.array([0.4, 0, 0, 0], np.float32)


def _record(rec: RunRecorder, steps: range) -> None:
    for i in steps:
        if i % 7 == 0:
            rec.add_frame(np.full((24, 32), i % 255, np.uint8), i // 7, 0.01 * i)
        state, out, cmd = _tick(i)
        rec.add_step(state, out, cmd, i // 7)


def test_ctrl_c_to_the_process_group_does_not_cost_the_last_rows(tmp_path):
    rec = RunRecorder(tmp_path / "run", chunk_steps=40)
    os.kill(rec._process.pid, signal.SIGINT)  # what a terminal's Ctrl-C sends it along with the runtime
    _record(rec, range(100))
    summary = rec.close()
    assert summary["rows"] == 100 and summary["dropped"] == 0
    for fmt in ("native", "authors"):
        log = read_run(tmp_path / "run" / fmt)
        assert len(log) == 100
        np.testing.assert_array_equal(log.steps.get(("latent", "z"))[:, 0].numpy(), np.arange(100))


def test_a_dead_writer_is_named_at_the_next_tick_and_keeps_its_commits(tmp_path):
    rec = RunRecorder(tmp_path / "run", formats=("native",), chunk_steps=20)
    _record(rec, range(50))
    # two chunks committed before the kill; the writer process imports torch first, which on a loaded
    # 2-core machine can take most of a minute
    deadline = time.monotonic() + 120
    while len(list((tmp_path / "run" / "native").glob("chunk_*"))) < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert len(list((tmp_path / "run" / "native").glob("chunk_*"))) == 2, "the writer committed no two chunks"
    rec._process.kill()
    rec._process.wait()
    with pytest.raises(RuntimeError, match="recorder stopped.*exit code"):
        for i in range(50, 10_000):  # the sender notices the broken pipe within a few items
            _record(rec, range(i, i + 1))
    with pytest.raises(RuntimeError, match="recorder"):
        rec.close()
    assert len(read_run(tmp_path / "run" / "native")) == 40


def test_a_script_without_a_main_guard_records(tmp_path):
    script = tmp_path / "record.py"
    script.write_text(
        textwrap.dedent(
            f"""
            import sys
            sys.path.insert(0, {os.path.dirname(__file__)!r})
            from test_recorder import _record
            from torchloco.deploy.recorder import RunRecorder
            rec = RunRecorder({str(tmp_path / "run")!r}, chunk_steps=25)
            _record(rec, range(60))
            print(rec.close()["rows"])
            """
        )
    )
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip().splitlines()[-1] == "60"
    assert len(read_run(tmp_path / "run" / "native")) == 60


def test_the_files_are_written_outside_the_control_process(tmp_path):
    """The control process only queues rows: the stacking, memory-mapping and fsyncs of a commit run
    elsewhere, so they cannot take the interpreter lock from the control loop (a writer thread did,
    and every native commit cost the runtime deadlines)."""
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    rec = RunRecorder(tmp_path / "run", chunk_steps=100)
    before = time.process_time()
    _record(rec, range(3000))
    summary = rec.close()
    ours = time.process_time() - before
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    theirs = after.ru_utime + after.ru_stime - children.ru_utime - children.ru_stime  # the writer's whole life
    assert summary["rows"] == 3000 and len(list((tmp_path / "run" / "native").glob("chunk_*"))) == 30
    assert ours < 0.5 * theirs, (ours, theirs)
