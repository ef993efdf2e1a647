"""TorchScript and ONNX exports of the policy, a g_0-shaped network and the vision module g_i: the
exports compute what their modules compute, and a file of another kind, a checkpoint or a damaged
file is refused with an error naming it and what was expected."""

import json

import pytest
import torch
from helpers.checkpoints import save_small_checkpoint
from torch import nn

from torchloco.deploy.export import FlatPolicy, export_policy
from torchloco.deploy.onnx_runtime import OnnxModule, OnnxPolicy
from torchloco.deploy.export_record import ExportError, record_path
from torchloco.deploy.onnx_export import export_onnx, export_policy_onnx
from torchloco.deploy.torchscript_export import export_torchscript, load_torchscript
from torchloco.deploy.vision_export import export_vision_onnx, export_vision_torchscript
from torchloco.modules import make_models
from torchloco.modules.vision import make_vision_predictor

SMALL = {"mu_hidden": [16], "actor_hidden": [32], "critic_hidden": [32]}
TOL = 1e-5
H, W = 64, 96  # small frames: the parity does not depend on the resolution, the test time does


class G0Shaped(nn.Module):
    """The released g_0's shape class: per-step Linear 42 -> 32, three Conv1d over 50 steps, Linear -> 9."""

    def __init__(self):
        super().__init__()
        self.embed = nn.Linear(42, 32)
        self.convs = nn.Sequential(
            nn.Conv1d(32, 32, 8, 4),
            nn.LeakyReLU(),
            nn.Conv1d(32, 32, 5),
            nn.LeakyReLU(),
            nn.Conv1d(32, 32, 5),
            nn.LeakyReLU(),
        )
        self.out = nn.Linear(96, 9)

    def forward(self, proprio_history: torch.Tensor) -> torch.Tensor:
        x = nn.functional.leaky_relu(self.embed(proprio_history)).transpose(1, 2)
        return self.out(self.convs(x).flatten(1))


def _randn(*shape, seed=1):
    return torch.randn(*shape, generator=torch.Generator().manual_seed(seed))


def _max_diff(a, b):
    return float((a - b).abs().max())


@pytest.fixture(scope="module")
def policy():
    torch.manual_seed(0)
    return make_models(SMALL).policy


@pytest.fixture(scope="module")
def vision():
    torch.manual_seed(0)
    m = make_vision_predictor("0.5", H, W, 50, ["z0", "z1", "gamma_ahead"])
    with torch.no_grad():  # BatchNorm statistics away from their init, so folding them is really tested
        for bn in (mod for mod in m.modules() if isinstance(mod, nn.BatchNorm2d)):
            bn.running_mean.uniform_(-0.5, 0.5)
            bn.running_var.uniform_(0.5, 2.0)
    m.set_target_stats(torch.tensor([0.1, -0.2, 0.3]), torch.tensor([1.5, 0.5, 2.0]))
    return m


@pytest.fixture(scope="module")
def vision_files(vision, tmp_path_factory):
    d = tmp_path_factory.mktemp("vision")
    ts = export_vision_torchscript(vision, d / "vision.pt")
    ox = export_vision_onnx(vision, d / "vision.onnx")
    return d, ts, ox


def test_policy_torchscript_and_onnx_act_as_the_policy(policy, tmp_path):
    layout = export_policy(policy, tmp_path / "policy.pt", actuation={"action_scale": 0.45})
    ts, ts_record = load_torchscript(
        tmp_path / "policy.pt", expect="policy"
    )  # export_policy's files read as a policy's
    assert ts_record == layout
    obs = _randn(5, layout["obs_dim"])
    with torch.no_grad():
        ref = FlatPolicy(policy).eval()(obs)
        assert _max_diff(ts(obs), ref) <= TOL
    record = export_policy_onnx(policy, tmp_path / "policy.onnx", actuation={"action_scale": 0.45})
    assert json.loads((tmp_path / "policy.onnx.json").read_text()) == record
    assert {k: v for k, v in record.items() if k not in ("format", "kind", "graph")} == {
        k: v for k, v in layout.items() if k != "format"
    }  # export_policy's layout, format "onnx"
    assert record["format"] == "onnx" and record["kind"] == "policy"
    assert json.loads((tmp_path / "policy.json").read_text())["format"] == "torchscript"  # the .pt's record kept
    onnx_policy = OnnxPolicy(tmp_path / "policy.onnx")
    assert onnx_policy.obs_dim == layout["obs_dim"] and onnx_policy.actuation == {"action_scale": 0.45}
    assert _max_diff(onnx_policy(obs), ref) <= TOL
    assert _max_diff(onnx_policy(obs[:1]), ref[:1]) <= TOL  # the batch axis is dynamic
    assert not list(tmp_path.glob(".*tmp*"))  # temp files replaced or removed
    assert policy.training  # exports leave the caller's mode alone


def test_g0_shaped_network_exports_in_both_formats(tmp_path):
    torch.manual_seed(0)
    g0 = G0Shaped()
    hist = _randn(4, 50, 42)
    with torch.no_grad():
        ref = g0(hist)
    record = export_torchscript(g0, torch.zeros(1, 50, 42), tmp_path / "g0.pt", kind="adaptation", output_name="latent")
    assert record["graph"]["inputs"] == [{"name": "proprio_history", "shape": ["batch", 50, 42], "dtype": "float32"}]
    assert record["graph"]["outputs"] == [{"name": "latent", "shape": ["batch", 9], "dtype": "float32"}]
    ts, _ = load_torchscript(tmp_path / "g0.pt", expect="adaptation")
    assert _max_diff(ts(hist), ref) <= TOL
    export_onnx(g0, torch.zeros(1, 50, 42), tmp_path / "g0.onnx", kind="adaptation", output_name="latent")
    onnx_g0 = OnnxModule(tmp_path / "g0.onnx", expect="adaptation")
    assert _max_diff(onnx_g0(hist), ref) <= TOL
    assert abs(onnx_g0.run(hist.double().numpy()) - ref.numpy()).max() <= TOL  # float64 is cast, numpy runs too
    wrong_shape = r"g0.onnx'.*input 'proprio_history' has shape \[4, 42, 50\], expected \['batch', 50, 42\]"
    with pytest.raises(ValueError, match=wrong_shape):
        onnx_g0(hist.transpose(1, 2))


def test_a_failed_export_keeps_what_exists(tmp_path):
    g0 = G0Shaped()
    out = tmp_path / "g0.onnx"
    out.write_bytes(b"an earlier export")
    with pytest.raises(ExportError, match="differs from the module.*nothing written to .*g0.onnx"):
        export_onnx(g0, torch.zeros(1, 50, 42), out, kind="adaptation", tolerance=-1.0)
    with pytest.raises(ExportError, match="differs from the module.*nothing written to .*g0.pt"):
        export_torchscript(g0, torch.zeros(1, 50, 42), tmp_path / "g0.pt", kind="adaptation", tolerance=-1.0)
    assert out.read_bytes() == b"an earlier export"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g0.onnx"]


def test_vision_torchscript_matches_the_module(vision, vision_files):
    d, record, _ = vision_files
    frames = torch.randint(0, 256, (3, 3, H, W), dtype=torch.uint8, generator=torch.Generator().manual_seed(2))
    hist = _randn(3, 50, 6)
    vision.eval()
    with torch.no_grad():
        ref = vision(frames, hist)
    ts, loaded = load_torchscript(d / "vision.pt", expect="vision")
    assert loaded == record and record["batchnorm_folded"] and record["config"]["width_mult"] == "0.5"
    assert record["denormalize"]["std"] == pytest.approx([1.5, 0.5, 2.0])
    assert [i["dtype"] for i in record["graph"]["inputs"]] == ["uint8", "float32"]
    with torch.no_grad():
        assert _max_diff(ts(frames, hist), ref) <= TOL


def test_vision_onnx_matches_the_module(vision, vision_files):
    d, _, record = vision_files
    frames = torch.randint(0, 256, (2, 3, H, W), dtype=torch.uint8, generator=torch.Generator().manual_seed(3))
    hist = _randn(2, 50, 6)
    vision.eval()
    with torch.no_grad():
        ref = vision(frames, hist)
    g_i = OnnxModule(d / "vision.onnx", expect="vision")
    assert g_i.record == record and g_i.input_names == ["frames", "imu_history"]
    assert _max_diff(g_i(frames, hist), ref) <= TOL
    with pytest.raises(ValueError, match=r"vision.onnx'.*input 'frames' must be uint8, got float32"):
        g_i(frames.float(), hist)


def test_torchscript_of_another_kind_or_a_checkpoint_is_refused(vision_files, policy, tmp_path):
    d, _, _ = vision_files
    with pytest.raises(ExportError, match=r"vision.pt' is a 'vision' export, expected a 'policy' export"):
        load_torchscript(d / "vision.pt", expect="policy")
    ckpt = save_small_checkpoint(tmp_path / "ckpt_000000000123.pt", make_models(SMALL), SMALL)
    with pytest.raises(
        ExportError, match=r"ckpt_000000000123.pt' is a PyTorch checkpoint .*not a 'policy' TorchScript export"
    ):
        load_torchscript(ckpt, expect="policy")
    export_policy(policy, tmp_path / "policy.pt")
    damaged = tmp_path / "damaged.pt"
    damaged.write_bytes((tmp_path / "policy.pt").read_bytes()[:2000])
    record_path(damaged, "torchscript").write_text((tmp_path / "policy.json").read_text())
    with pytest.raises(ExportError, match=r"damaged.pt' is not a TorchScript archive"):
        load_torchscript(damaged, expect="policy")
    (tmp_path / "policy.json").unlink()
    with pytest.raises(ExportError, match=r"policy.pt': its export record .*policy.json' is missing"):
        load_torchscript(tmp_path / "policy.pt", expect="policy")
    with pytest.raises(ExportError, match=r"nope.pt' does not exist .*expected a 'vision' TorchScript export"):
        load_torchscript(tmp_path / "nope.pt", expect="vision")


def test_onnx_of_another_kind_a_checkpoint_or_a_damaged_file_is_refused(vision_files, tmp_path):
    d, _, _ = vision_files
    with pytest.raises(ExportError, match=r"vision.onnx' is a 'vision' export, expected a 'policy' export"):
        OnnxPolicy(d / "vision.onnx")
    with pytest.raises(
        ExportError, match=r"vision.pt' is a TorchScript export, not ONNX; expected a 'vision' ONNX export"
    ):
        OnnxModule(d / "vision.pt", expect="vision")
    ckpt = save_small_checkpoint(tmp_path / "ckpt_000000000123.pt", make_models(SMALL), SMALL)
    with pytest.raises(
        ExportError, match=r"ckpt_000000000123.pt' is a PyTorch checkpoint .*not a 'policy' ONNX export"
    ):
        OnnxPolicy(ckpt)
    corrupt = tmp_path / "corrupt.onnx"
    corrupt.write_bytes((d / "vision.onnx").read_bytes()[:5000])
    record_path(corrupt, "onnx").write_text((d / "vision.onnx.json").read_text())
    with pytest.raises(
        ExportError, match=r"corrupt.onnx' is corrupted or not an ONNX model .*expected a 'vision' ONNX export"
    ):
        OnnxModule(corrupt, expect="vision")
    record_path(corrupt, "onnx").unlink()
    with pytest.raises(ExportError, match=r"corrupt.onnx': its export record .*corrupt.onnx.json' is missing"):
        OnnxModule(corrupt, expect="vision")
