"""The runtime without a simulator: its imports, the vision loop (inline it gives what the training
env's VisionProducer gives; on its thread it runs at the camera rate beside the control loop), and
exports of the wrong kind refused with errors naming the file and what was expected."""

import json
import subprocess
import sys

import numpy as np
import pytest
import torch

from torchloco.deploy.export import export_policy
from torchloco.deploy.interface import Frame, RobotState, RobotStopped
from torchloco.deploy.networks import MANIFEST_FORMAT, load_deployment
from torchloco.deploy.export_record import ExportError
from torchloco.deploy.torchscript_export import export_torchscript
from torchloco.deploy.runtime import Runtime, RuntimeConfig
from torchloco.deploy.system_export import LatentsOfG0
from torchloco.deploy.vision_export import export_vision_torchscript
from torchloco.modules import make_models, with_latent_producer
from torchloco.modules.adaptation import AdaptationNet
from torchloco.modules.vision import make_vision_predictor

SMALL = {"mu_hidden": [16], "actor_hidden": [32], "critic_hidden": [32]}
ACTUATION = {"action_scale": [0.45, 0.8, 0.8], "action_clip": 1.0, "action_delay": 2}
H, W = 32, 48


def test_runtime_core_imports_no_simulator_or_trainer():
    code = (
        "import sys\nfrom torchloco.deploy import Runtime, RuntimeConfig, load_deployment, RobotInterface\n"
        "import torchloco.deploy.runtime, torchloco.deploy.vision_loop, torchloco.deploy.networks\n"
        "print(sorted({m.split('.')[0] for m in sys.modules} & {'newton', 'warp', 'torchrl', 'tensordict', 'hydra'}))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


@pytest.fixture(scope="module")
def lookahead_system(tmp_path_factory):
    d = tmp_path_factory.mktemp("system")
    torch.manual_seed(0)
    head = with_latent_producer(make_models(SMALL, lookahead=True).policy, None)
    export_policy(head, d / "policy.pt", actuation=ACTUATION)
    g0 = AdaptationNet()
    export_torchscript(
        LatentsOfG0(g0),
        torch.zeros(1, 50, 42),
        d / "adaptation.pt",
        kind="adaptation",
        layout={"z_dim": 8, "gamma_dim": 1},
        input_names=["proprio_history"],
        output_name="latent",
    )
    vision = make_vision_predictor("0.5", H, W, 50, ["gamma_ahead"])
    vision.set_target_stats(torch.tensor([0.3]), torch.tensor([2.0]))
    export_vision_torchscript(vision, d / "vision.pt")
    (d / "deployment.json").write_text(
        json.dumps(
            {
                "format": MANIFEST_FORMAT,
                "version": 1,
                "policy": "policy.pt",
                "adaptation": "adaptation.pt",
                "vision": {"path": "vision.pt", "frame_spacing": 2, "camera_rate": 15.0},
            }
        )
    )
    return d, vision


class FakeRobot:
    """Standing still with a little noise; a new random frame every 1/15 s of its clock."""

    def __init__(self, ticks: int, dt: float = 0.01, seed: int = 0):
        self.rng = np.random.default_rng(seed)
        self.ticks, self.dt, self.i = ticks, dt, 0
        self.frames = [self.rng.integers(0, 256, (H * 2, W * 2, 3), dtype=np.uint8) for _ in range(ticks // 6 + 2)]
        self.states = [
            RobotState(
                i * dt,
                self.rng.normal(0, 0.05, 2),
                np.array((0.0, 0.8, -1.5) * 4) + self.rng.normal(0, 0.05, 12),
                self.rng.normal(0, 0.5, 12),
            )
            for i in range(ticks)
        ]

    def read_state(self):
        if self.i >= self.ticks:
            raise RobotStopped("done")
        return self.states[self.i]

    def send_joint_targets(self, q):
        self.i += 1

    def latest_frame(self):
        c = int(self.i * self.dt * 15.0 + 1e-9)
        return Frame(self.frames[c], c, c / 15.0)


def test_inline_vision_gives_what_the_training_producer_gives(lookahead_system):
    from tensordict import TensorDict

    from torchloco import keys
    from torchloco.data.frames import fit_frame
    from torchloco.deploy.vision_loop import to_gray
    from torchloco.modules.vision import fused_for_inference
    from torchloco.modules.vision_producer import VisionProducer

    d, vision = lookahead_system
    system = load_deployment(d / "deployment.json")
    robot, seen = FakeRobot(60), []
    rt = Runtime(system, robot, RuntimeConfig(pace="fast", command=(0.3, 0.0, 0.1, 0.0)))
    step = rt.controller.step
    rt.controller.step = lambda s, c, g: seen.append(g.copy()) or step(s, c, g)
    report = rt.run()
    assert (
        report.ticks == 60 and report.vision["mode"] == "inline" and report.vision["iterations"] == 9
    )  # counters 0..8

    producer = VisionProducer(fused_for_inference(vision), frame_spacing=2)
    ref, last = [], -1
    for i, s in enumerate(robot.states):
        c = int(i * 0.01 * 15.0 + 1e-9)
        gray = fit_frame(to_gray(robot.frames[c]), H, W)
        td = TensorDict(
            {
                keys.CAMERA_GRAY: torch.from_numpy(gray)[None],
                keys.CAMERA_IS_NEW: torch.tensor([[c != last]]),
                keys.ROLL_PITCH: torch.tensor(s.roll_pitch, dtype=torch.float32)[None],
                keys.COMMAND: torch.tensor([[0.3, 0.0, 0.1, 0.0]]),
            },
            batch_size=[1],
        )
        last = c
        ref.append(producer(td).get(keys.LATENT_GAMMA_AHEAD)[0].numpy())
    np.testing.assert_allclose(np.stack(seen), np.stack(ref), atol=1e-5)


def test_vision_thread_runs_at_the_camera_rate(lookahead_system):
    d, _ = lookahead_system
    system = load_deployment(d / "deployment.json")
    robot = FakeRobot(100)
    report = Runtime(system, robot, RuntimeConfig(pace="realtime")).run()
    assert report.ticks == 100 and report.vision["mode"] == "thread"
    assert 10 <= report.vision["iterations"] <= 17, report.vision  # 1 s at 15 Hz


def test_wrong_kinds_are_refused_naming_the_file(lookahead_system, tmp_path):
    d, _ = lookahead_system
    with pytest.raises(ExportError, match=r"vision\.pt.*is a 'vision' export, expected a 'policy'"):
        load_deployment(d / "vision.pt")
    ckpt = tmp_path / "ckpt_000000004096.pt"
    torch.save({"policy": {}, "stage": "ppo"}, ckpt)
    with pytest.raises(ExportError, match=r"ckpt_000000004096\.pt.*checkpoint.*export it first"):
        load_deployment(ckpt)
    with pytest.raises(ExportError, match=r"reads 'latent/gamma_ahead'.*vision module"):
        load_deployment(d / "policy.pt", adaptation=d / "adaptation.pt")
    with pytest.raises(ExportError, match=r"adaptation\.pt.*expected a 'policy'"):
        load_deployment(d / "adaptation.pt")
    torch.manual_seed(0)
    export_policy(make_models(SMALL).policy, tmp_path / "teacher.pt", actuation=ACTUATION)
    with pytest.raises(ExportError, match=r"teacher\.pt.*reads \['priv/extrinsics', 'priv/h_t'\].*robot does not have"):
        load_deployment(tmp_path / "teacher.pt")
    (tmp_path / "other.json").write_text(json.dumps({"format": "torchloco.vision_system"}))
    with pytest.raises(ExportError, match=r"other\.json.*'torchloco.vision_system'.*expected a deployment manifest"):
        load_deployment(tmp_path / "other.json")
