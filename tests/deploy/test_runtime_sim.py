"""The runtime on the simulator backend: the shipped deployable policy walks 10 simulated seconds on
flat ground at real-time pace without a fall or a missed deadline, its run is recorded in both log
formats, and replaying either recording through the same system gives back the recorded latents.

One real-time run (about 10 s of wall time plus the env's start) serves every test here."""

import os
import warnings

import numpy as np
import pytest

from torchloco.data.io import read_run
from torchloco.deploy.networks import load_deployment
from torchloco.deploy.recorder import RunRecorder
from torchloco.deploy.replay import ReplayRobot, compare_latents
from torchloco.deploy.runtime import Runtime, RuntimeConfig
from torchloco.deploy.system_export import export_deployment

SECONDS = 10.0
COMMAND = (0.4, 0.0, 0.0, 0.0)


@pytest.fixture(scope="module")
def walked(tmp_path_factory):
    from torchloco.deploy.sim_backend import SimRobot

    d = tmp_path_factory.mktemp("deploy")
    export_deployment("pretrained:blind_stairs_g0", d / "system")
    system = load_deployment(d / "system" / "deployment.json")
    # a small camera: the recording then holds frames, as a collection for CMS needs
    robot = SimRobot(
        terrain={"flat": 1.0}, camera={"width": 32, "height": 24}, latency_steps=system.actuation["action_delay"]
    )
    start = robot.base_position()
    # real-time priority as on a robot: on a shared 2-core machine other processes otherwise delay
    # wake-ups by tens of ms (measured at load 3-4: 44-73 missed deadlines in 5 s; with it, none)
    cfg = RuntimeConfig(duration=SECONDS, pace="realtime", command=COMMAND, priority=50)
    report = Runtime(system, robot, cfg, recorder=RunRecorder(d / "run", chunk_steps=300)).run()
    return d, system, report, robot.base_position() - start


def test_walks_ten_seconds_in_real_time(walked):
    _, _, report, moved = walked
    c = report.control
    assert report.stopped is None, report.stopped
    assert report.ticks == int(SECONDS * 100)
    assert report.robot_time_s == pytest.approx(SECONDS - 0.01)
    detail = {k: c[k] for k in ("missed_deadlines", "skipped", "first_missed", "late_ms", "total_ms", "work_ms")}
    detail["steal_s"] = report.steal_s
    # No deadline may be missed on a machine with a core to spare. Two things outside the runtime can
    # hold ticks back even at real-time priority: other jobs loading the machine beyond its cores, and
    # a hypervisor running another guest (on the 2-core CI VM a bare busy loop runs at 12-32% speed for
    # a few ms now and then, and 10 s of the runtime without any recorder missed 0-12 deadlines, in
    # bursts, in the runs whose steal time was above zero). Where either was seen (steal_s counts in
    # 10 ms steps), a miss in 50 ticks is tolerated; the report's late_ms and steal_s say how much.
    overloaded = os.getloadavg()[0] > (os.cpu_count() or 1)
    stolen = report.steal_s is not None and report.steal_s >= 0.01
    allowed = report.ticks // 50 if overloaded or stolen else 0
    assert c["missed_deadlines"] <= allowed and c["skipped"] <= allowed, detail
    assert report.wall_s < SECONDS + 0.5
    assert np.hypot(*moved[:2]) > 1.5, f"moved {moved} m in {SECONDS} s at 0.4 m/s"


def test_recording_in_both_formats(walked):
    d, _, report, _ = walked
    assert report.recording["rows"] == 1000 and report.recording["dropped"] == 0
    native, authors = read_run(d / "run" / "native"), read_run(d / "run" / "authors")
    assert len(native) == len(authors) == 1000
    assert len(list((d / "run" / "native").glob("chunk_*"))) == 4  # 300-step chunks, the last one partial
    assert len(native.frames) == len(authors.frames) == report.recording["frames"] >= 140  # 15 Hz
    np.testing.assert_array_equal(
        native.steps.get(("camera", "counter")).numpy(), authors.steps.get(("camera", "counter")).numpy()
    )
    z = native.steps.get(("latent", "z")).numpy()
    assert np.isfinite(z).all() and z.std(0).max() > 0
    np.testing.assert_array_equal(z, authors.steps.get(("latent", "z")).numpy())


@pytest.mark.parametrize("fmt", ["native", "authors"])
def test_replay_reproduces_the_latents(walked, fmt):
    d, system, _, _ = walked
    logged = read_run(d / "run" / fmt)
    robot = ReplayRobot(logged)
    out = d / f"replay_{fmt}"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        report = Runtime(
            system, robot, RuntimeConfig(pace="fast"), recorder=RunRecorder(out, formats=("native",))
        ).run()
    assert report.ticks == len(logged) and report.stopped.startswith("end of the log")
    diff = compare_latents(read_run(out / "native"), logged)
    assert diff["rows"] == 1000 and diff["z"]["rows"] == 1000
    assert diff["z"]["max_abs"] <= 1e-5 and diff["gamma_t"]["max_abs"] <= 1e-5, diff
