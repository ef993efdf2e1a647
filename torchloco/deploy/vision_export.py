"""Export the vision module ``g_i`` (:class:`torchloco.modules.vision.VisionPredictor`).

The exported network is the predictor's forward with every BatchNorm folded into its conv
(:func:`torchloco.modules.vision.fused_for_inference`: the same function in eval mode, fewer
operations):

    frames [batch, 3, H, W] uint8, imu_history [batch, T, 6] float32 -> cms_prediction [batch, D] float32

The prediction is z-scored, as the module's; the record (kind ``"vision"``) carries what a
runtime needs to use it: the module's ``config`` (resolution, history, width), the target names
and ``denormalize`` (``latent = prediction * std + mean``).
"""

from __future__ import annotations

import os
from typing import Any

import torch
from torch import nn

from torchloco import keys
from torchloco.deploy.onnx_export import OPSET, export_onnx
from torchloco.deploy.torchscript_export import export_torchscript
from torchloco.modules.vision import VisionPredictor, fused_for_inference

KIND = "vision"
INPUT_NAMES = ("frames", "imu_history")
OUTPUT_NAME = "cms_prediction"


def _predictor(module: nn.Module) -> VisionPredictor:
    inner = getattr(module, "module", module)  # make_vision_module's TensorDictModule wraps the predictor
    if not isinstance(inner, VisionPredictor):
        raise TypeError(f"expected a VisionPredictor (or make_vision_module's wrapper), got {type(module).__name__}")
    return inner


def example_inputs(predictor: VisionPredictor, batch: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
    """Zero ``frames`` (uint8) and ``imu_history`` shaped for ``predictor``."""
    c = predictor.config
    return (
        torch.zeros(batch, 3, c["height"], c["width"], dtype=torch.uint8),
        torch.zeros(batch, c["history"], c["imu_dim"]),
    )


def vision_layout(predictor: VisionPredictor, source: dict[str, Any] | None = None) -> dict[str, Any]:
    """The record's description of ``predictor`` (its config, outputs and target statistics)."""
    layout: dict[str, Any] = {
        "config": dict(predictor.config),
        "output": {
            "key": keys.CMS_PREDICTION,
            "dim": int(predictor.config["out_dim"]),
            "names": predictor.config["target_names"],
            "meaning": "z-scored targets: latent = prediction * denormalize.std + denormalize.mean",
        },
        "denormalize": {"mean": predictor.target_mean.tolist(), "std": predictor.target_std.tolist()},
        "batchnorm_folded": True,
    }
    if source is not None:
        layout["source"] = dict(source)
    return layout


def _deployable(module: nn.Module, channels_last: bool = False) -> tuple[VisionPredictor, nn.Module]:
    predictor = _predictor(module)
    model = fused_for_inference(predictor)  # a copy in eval mode: the caller's module is left as it is
    if channels_last:
        model = model.to(memory_format=torch.channels_last)
    return predictor, model


def export_vision_torchscript(
    module: nn.Module,
    path: str | os.PathLike,
    batch: int = 1,
    channels_last: bool = True,
    source: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """``g_i`` as frozen TorchScript at ``path`` (record ``path`` with ``.json``); returns the record.

    ``channels_last`` stores the convolutions' weights channels-last, the faster layout for the
    CPU's convolutions at batch 1 (docs/cms.md); the inputs stay as they come.
    """
    predictor, model = _deployable(module, channels_last)
    layout = {**vision_layout(predictor, source), "channels_last": channels_last}
    return export_torchscript(
        model,
        example_inputs(predictor, batch),
        path,
        kind=KIND,
        layout=layout,
        input_names=INPUT_NAMES,
        output_name=OUTPUT_NAME,
    )


def export_vision_onnx(
    module: nn.Module, path: str | os.PathLike, batch: int = 1, opset: int = OPSET, source: dict[str, Any] | None = None
) -> dict[str, Any]:
    """``g_i`` as ONNX at ``path`` (record ``path`` + ``.json``, batch axis dynamic); returns the record."""
    predictor, model = _deployable(module)
    return export_onnx(
        model,
        example_inputs(predictor, batch),
        path,
        kind=KIND,
        layout=vision_layout(predictor, source),
        input_names=INPUT_NAMES,
        output_name=OUTPUT_NAME,
        opset=opset,
    )
