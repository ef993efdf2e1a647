"""ONNX export of the deployable policy behind g_0 (inputs ``[proprio, proprio_history]``): the
layout keeps the history's shape, and onnxruntime gives the module's and the TorchScript export's
actions; the shipped pretrained:blind_stairs_g0 exports split for the runtime, in ONNX, to the same
actions as the shipped file."""

import json

import numpy as np
import torch

from torchloco.deploy.export import FlatPolicy, export_policy
from torchloco.deploy.networks import Network, load_deployment
from torchloco.deploy.onnx_export import export_policy_onnx
from torchloco.deploy.torchscript_export import load_torchscript
from torchloco.deploy.onnx_runtime import OnnxPolicy
from torchloco.deploy.system_export import export_deployment
from torchloco.modules import make_models
from torchloco.modules.adaptation import deployable_policy, make_adaptation_module

SMALL = {"mu_hidden": [16], "actor_hidden": [32], "critic_hidden": [32]}
TOL = 1e-5


def test_deployable_layout_exports_to_onnx(tmp_path):
    torch.manual_seed(0)
    g0 = make_adaptation_module()
    with torch.no_grad():  # normaliser statistics away from their init, so they are really in the graph
        g0.module.norm.mean.uniform_(-0.5, 0.5)
        g0.module.norm.var.uniform_(0.5, 2.0)
    policy = deployable_policy(make_models(SMALL).policy, g0)
    record = export_policy_onnx(policy, tmp_path / "policy.onnx")
    export_policy(policy, tmp_path / "policy.pt")
    inputs = [(s["key"], s.get("shape")) for s in record["inputs"]]
    assert inputs == [("proprio", None), ("proprio_history", [50, 42])] and record["obs_dim"] == 42 + 50 * 42
    obs = torch.randn(3, record["obs_dim"], generator=torch.Generator().manual_seed(1))
    onnx_out = OnnxPolicy(tmp_path / "policy.onnx")(obs)
    ts, _ = load_torchscript(tmp_path / "policy.pt", expect="policy")
    with torch.no_grad():
        ref = FlatPolicy(policy.eval())(obs)
        assert float((onnx_out - ref).abs().max()) <= TOL
        assert float((onnx_out - ts(obs)).abs().max()) <= TOL
    # load_policy reads the .onnx as it reads the .pt: same inputs, same actions through TensorDict keys
    from tensordict import TensorDict

    from torchloco.eval.system import load_policy

    by_onnx, by_ts = load_policy(tmp_path / "policy.onnx"), load_policy(tmp_path / "policy.pt")
    assert by_onnx.inputs == by_ts.inputs and by_onnx.kind == "exported" and not by_onnx.privileged_inputs
    td = TensorDict({"proprio": obs[:, :42], "proprio_history": obs[:, 42:].reshape(3, 50, 42)}, batch_size=[3])
    with torch.no_grad():
        a_onnx = by_onnx.module(td.clone()).get("action")
        a_ts = by_ts.module(td.clone()).get("action")
    assert float((a_onnx - a_ts).abs().max()) <= TOL


def test_shipped_g0_policy_splits_to_onnx_with_the_same_actions(tmp_path):
    manifest = export_deployment("pretrained:blind_stairs_g0", tmp_path, fmt="onnx")
    assert manifest["policy"] == "policy.onnx" and manifest["split_max_abs_diff"] <= TOL
    system = load_deployment(tmp_path / "deployment.json")
    assert system.input_keys == ["proprio", "latent/z", "latent/gamma_t"] and system.history == 50
    record = json.loads((tmp_path / "adaptation.onnx.json").read_text())
    assert record["kind"] == "adaptation" and record["graph"]["inputs"][0]["shape"] == ["batch", 50, 42]
    shipped = Network("pretrained:blind_stairs_g0", "policy")
    obs = np.random.default_rng(0).normal(size=(4, 42 + 50 * 42)).astype(np.float32)
    latent = system.adaptation(obs[:, 42:].reshape(4, 50, 42))
    split = system.policy(np.concatenate([obs[:, :42], latent], -1))
    assert np.abs(split - shipped(obs)).max() <= TOL


def test_export_records_g0_windows_and_rebuilds_with_them(tmp_path):
    """The weights do not say which observations g_0's windows read, nor its activation: the layout does
    (``"g0"``), and the rebuilt policy acts as the export; a layout without it (an older export) rebuilds the
    released windows."""
    from torchloco.modules.adaptation import AdaptationConfig
    from torchloco.modules.exported import deployable_from_exported

    torch.manual_seed(0)
    for align, activation in ((True, "elu"), (False, "leaky_relu")):  # neither shows in the weights
        g0 = make_adaptation_module(AdaptationConfig(align_newest=align, activation=activation))
        policy = deployable_policy(make_models(SMALL).policy, g0)
        layout = export_policy(policy, tmp_path / "policy.pt")
        assert layout["g0"]["align_newest"] is align
        scripted = torch.jit.load(str(tmp_path / "policy.pt"))
        obs = torch.randn(5, layout["obs_dim"])
        rebuilt, _, acfg = deployable_from_exported(scripted.state_dict(), layout)
        assert acfg["align_newest"] is align and acfg["activation"] == activation
        with torch.no_grad():
            assert float((FlatPolicy(rebuilt.eval())(obs) - scripted(obs)).abs().max()) <= TOL
    del layout["g0"]
    assert deployable_from_exported(scripted.state_dict(), layout)[2]["align_newest"] is False
