"""Export a deployed system for the runtime: the policy head, ``g_0`` and (optionally) ``g_i`` as
separate files plus a manifest, in TorchScript or ONNX.

    python recipes/deploy.py export --policy pretrained:blind_stairs_g0 --out deploy/ --format onnx

A policy behind ``g_0`` exports as one network (``[proprio, proprio_history] -> action``, e.g. the
shipped ``pretrained:blind_stairs_g0``); split, the runtime sees ``g_0``'s latents, records them
and lets a replay compare them with a log's. The split is checked against the whole: the head
behind the exported ``g_0`` must give the source's actions to 1e-5 on random inputs.

Written into ``out_dir``: ``policy.{pt,onnx}`` (kind ``policy``: ``[proprio, latent/z,
latent/gamma_t(, latent/gamma_ahead)] -> action``), ``adaptation.{pt,onnx}`` (kind ``adaptation``:
``proprio_history [batch, L, 42] -> [z, gamma_t]``), ``vision.{pt,onnx}`` when a vision module is
given, each with its record, and ``deployment.json`` (:mod:`torchloco.deploy.networks`). This
module is export code: it imports the TensorDict modules; the runtime never imports it.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch
from torch import nn

from torchloco.configutil import write_json
from torchloco.deploy.networks import MANIFEST_FORMAT, MANIFEST_VERSION, Network
from torchloco.deploy.export_record import ExportError
from torchloco.deploy.onnx_export import export_onnx, export_policy_onnx
from torchloco.deploy.torchscript_export import export_torchscript

SUFFIX = {"torchscript": ".pt", "onnx": ".onnx"}


class LatentsOfG0(nn.Module):
    """``g_0`` returning one tensor ``[z, gamma_t]`` (an exported network has one output)."""

    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, proprio_history: torch.Tensor) -> torch.Tensor:
        return torch.cat(self.net(proprio_history), -1)


def _tensordict_policy(source: str | os.PathLike):
    from torchloco.eval.system import adaptation_module, tensordict_policy

    loaded = tensordict_policy(source)
    g0 = adaptation_module(loaded.module)
    if g0 is None:
        raise ExportError(
            f"policy {str(source)!r} has no adaptation module g_0 (stage {loaded.stage!r}); a robot "
            "needs a policy behind g_0: an adaptation checkpoint or its export"
        )
    return loaded, g0


@torch.no_grad()
def _check_split(
    loaded, head_module: nn.Module, out_dir: Path, files: dict[str, Path], history: int, tolerance: float
) -> float:
    """Largest difference of the exported head from its module, and (blind policies) of the exported
    head behind the exported ``g_0`` from the whole policy."""
    from torchloco.deploy.export import FlatPolicy

    g = torch.Generator().manual_seed(0)
    head, g0 = Network(files["policy"], "policy"), Network(files["adaptation"], "adaptation")
    flat_head = FlatPolicy(head_module).eval()
    x = torch.randn(8, flat_head.obs_dim, generator=g)
    diffs = {"head": float((torch.from_numpy(head(x.numpy())) - flat_head(x)).abs().max())}
    names = [s["key"] for s in head.record["inputs"]]
    if "latent/gamma_ahead" not in names:  # a lookahead whole reads h_ahead through delta: nothing to compare
        whole = FlatPolicy(loaded.module.eval()).eval()
        obs = torch.randn(8, whole.obs_dim, generator=g)
        latent = g0(obs[:, 42 : 42 + history * 42].reshape(8, history, 42).numpy())
        parts = {"proprio": obs[:, :42].numpy(), "latent/z": latent[:, :-1], "latent/gamma_t": latent[:, -1:]}
        flat = torch.cat([torch.from_numpy(parts[k]).reshape(8, -1) for k in names], -1)
        diffs["split"] = float((torch.from_numpy(head(flat.numpy())) - whole(obs)).abs().max())
    worst = max(diffs.values())
    if not worst <= tolerance:
        raise ExportError(f"the export in {str(out_dir)!r} differs from its policy by {diffs} (> {tolerance:g})")
    return worst


def _export_vision(
    vision: Any, out_dir: Path, fmt: str, frame_spacing: int | None, camera_rate: float | None
) -> dict[str, Any]:
    from torchloco.deploy.vision_export import export_vision_onnx, export_vision_torchscript

    path = Path(str(vision))
    if path.suffix == ".onnx" or _is_export(path):  # already exported: checked, then referred to
        Network(path, "vision")
        return {
            "path": str(path.resolve()),
            "frame_spacing": int(frame_spacing or 4),
            "camera_rate": float(camera_rate or 15.0),
        }
    from torchloco.modules.vision import load_vision_checkpoint

    try:
        predictor, sample_cfg, state = load_vision_checkpoint(path)
    except (FileNotFoundError, ValueError) as err:
        raise ExportError(f"vision module {str(path)!r}: {err}; expected a CMS checkpoint or a vision export") from err
    target = out_dir / f"vision{SUFFIX[fmt]}"
    source = {"checkpoint": str(path)}
    (export_vision_onnx if fmt == "onnx" else export_vision_torchscript)(predictor, target, source=source)
    return {
        "path": target.name,
        "frame_spacing": int(frame_spacing or sample_cfg.frame_spacing),
        "camera_rate": float(camera_rate or state.get("camera_rate") or 15.0),
    }


def _is_export(path: Path) -> bool:
    from torchloco.deploy.export_record import zip_kind

    return path.is_file() and zip_kind(path) == "torchscript"


def export_deployment(
    policy: str | os.PathLike,
    out_dir: str | os.PathLike,
    fmt: str = "torchscript",
    vision: str | os.PathLike | None = None,
    frame_spacing: int | None = None,
    camera_rate: float | None = None,
    overwrite: bool = False,
    tolerance: float = 1e-5,
) -> dict[str, Any]:
    """Export ``policy`` (a policy behind ``g_0``: adaptation checkpoint or export) split for the runtime.

    Returns the manifest (also written as ``out_dir/deployment.json``).

    Raises:
        ExportError: the policy has no ``g_0``, or the split differs from it.
        FileExistsError: ``out_dir`` already holds a manifest and ``overwrite`` is off.
    """
    if fmt not in SUFFIX:
        raise ValueError(f"format {fmt!r}; expected one of {sorted(SUFFIX)}")
    from torchloco.modules import with_latent_producer

    out = Path(out_dir)
    manifest_path = out / "deployment.json"
    if manifest_path.exists() and not overwrite:
        raise FileExistsError(f"{str(manifest_path)!r} exists; pass overwrite=True (--force) to replace it")
    out.mkdir(parents=True, exist_ok=True)
    loaded, g0 = _tensordict_policy(policy)
    head = with_latent_producer(loaded.module, None).eval()
    net = g0.module.eval()
    c = net.cfg
    files = {"policy": out / f"policy{SUFFIX[fmt]}", "adaptation": out / f"adaptation{SUFFIX[fmt]}"}
    record = {"actuation": loaded.actuation, "commands": loaded.commands, "source": {"policy": str(policy)}}
    if fmt == "onnx":
        export_policy_onnx(head, files["policy"], **record)
    else:
        from torchloco.deploy.export import export_policy

        export_policy(head, files["policy"], **record)
    layout = {
        "z_dim": c.z_dim,
        "gamma_dim": c.gamma_dim,
        "history": c.history,
        "output": {
            "names": [f"z_{i}" for i in range(c.z_dim)] + ["gamma_t"] * c.gamma_dim,
            "meaning": "g_0's latents [z, gamma_t], in the units the policy head reads",
        },
        "source": {"policy": str(policy)},
    }
    example = torch.zeros(1, c.history, c.obs_dim)
    (export_onnx if fmt == "onnx" else export_torchscript)(
        LatentsOfG0(net),
        example,
        files["adaptation"],
        kind="adaptation",
        layout=layout,
        input_names=["proprio_history"],
        output_name="latent",
    )
    diff = _check_split(loaded, head, out, files, c.history, tolerance)
    manifest: dict[str, Any] = {
        "format": MANIFEST_FORMAT,
        "version": MANIFEST_VERSION,
        "policy": files["policy"].name,
        "adaptation": files["adaptation"].name,
        "source": str(policy),
        "split_max_abs_diff": diff,
    }
    if vision is not None:
        manifest["vision"] = _export_vision(vision, out, fmt, frame_spacing, camera_rate)
    write_json(manifest_path, manifest)
    return manifest
