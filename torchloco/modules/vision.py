"""The vision module ``g_i`` of cross-modal supervision, with our own ShuffleNetV2 backbone.

    frames [B, 3, H, W] uint8 (current, -k, -2k) ─▶ ShuffleNetV2 (no pool, no fc) ─▶ [B, 1024, h, w]
        ─▶ GELU, 1x1 conv 1024→16, GELU, 1x1 conv 16→2, GELU, flatten ─▶ [B, 2·h·w]
    imu_history [B, T, 6] ─▶ Linear 6→32, three Conv1d (k 6/4/4, stride 2), Linear → 128 ─▶ [B, 128]
    concat ─▶ Linear (2·h·w + 128)→128, GELU, →64, GELU, →D ─▶ cms_prediction [B, D] (z-scored)

``h = ceil(H / 32)``, ``w = ceil(W / 32)``: 8 x 10 at the released 240 x 320, so the head input is
288 there. The prediction is in z-scored target units; the target statistics of the training runs
live in the module (``target_mean``, ``target_std`` buffers) and :meth:`VisionPredictor.denormalize`
turns a prediction back into latent units. TensorDict keys: in ``FRAMES``, ``IMU_HISTORY``; out
``CMS_PREDICTION`` (see :func:`make_vision_module`).

The backbone is :class:`~torchloco.modules.shufflenet.ShuffleNetV2Features`, torchvision's ShuffleNetV2 layer
for layer without its pool and fc.
"""

from __future__ import annotations

import copy
from typing import TYPE_CHECKING, Any, Sequence

import torch
from torch import nn
from torch.nn import functional as F

from torchloco import keys as K
from torchloco.modules.shufflenet import ShuffleNetV2Features, width_key

if TYPE_CHECKING:
    from torchloco.data.samples import SampleConfig

PIXEL_MEAN, PIXEL_STD = 0.45, 0.225  # grayscale normalisation of frames in [0, 1]


class HistoryEncoder(nn.Module):
    """1-D convolutional encoder of the IMU/command history: ``[B, T, C] -> [B, out_dim]``.

    Per step Linear C→32 + GELU, then Conv1d(32, 32, k) with k = 6, 4, 4 and stride 2 (GELU each),
    flatten, Linear → ``out_dim`` + GELU (flattened size 128 for T = 50, as released).
    """

    KERNELS = (6, 4, 4)

    def __init__(self, history: int = 50, in_dim: int = 6, hidden: int = 32, out_dim: int = 128):
        super().__init__()
        t = self.output_length(history)
        if t < 1:
            shortest = next(n for n in range(1, 1000) if self.output_length(n) >= 1)
            raise ValueError(f"history of {history} steps is too short for the IMU encoder (needs >= {shortest})")
        self.history, self.in_dim = history, in_dim
        self.encoder = nn.Linear(in_dim, hidden)
        self.convs = nn.ModuleList(nn.Conv1d(hidden, hidden, k, stride=2) for k in self.KERNELS)
        self.out = nn.Linear(hidden * t, out_dim)

    @classmethod
    def output_length(cls, history: int) -> int:
        """Time steps left after the three strided convolutions (< 1: too short)."""
        t = history
        for k in cls.KERNELS:
            if t < k:
                return 0
            t = (t - k) // 2 + 1
        return t

    def forward(self, hist: torch.Tensor) -> torch.Tensor:
        if hist.shape[-2:] != (self.history, self.in_dim):
            raise ValueError(f"imu_history has shape {tuple(hist.shape)}, expected [B, {self.history}, {self.in_dim}]")
        x = F.gelu(self.encoder(hist)).transpose(1, 2)  # [B, hidden, T]
        for conv in self.convs:
            x = F.gelu(conv(x))
        return F.gelu(self.out(x.flatten(1)))


class VisionPredictor(nn.Module):
    """``g_i``: three stacked frames + IMU/command history -> z-scored latent targets.

    Args:
        width_mult: ShuffleNetV2 width (``"0.5"`` or ``"1.0"``; released 1.0).
        height, width: input resolution [px] (240 x 320 released).
        history: IMU/command history length [steps].
        imu_dim: values per history step (roll, pitch, command 4 = 6).
        out_dim: predicted values (10 for ``[z, gamma_t, gamma_ahead]``).
        target_names: names of the predicted columns (kept for checkpoints and logs).
        img_channels: channels after the 1 x 1 reduction (2 released).

    Attributes:
        in_keys, out_keys: TensorDict keys for :class:`tensordict.nn.TensorDictModule`.
    """

    in_keys = [K.FRAMES, K.IMU_HISTORY]
    out_keys = [K.CMS_PREDICTION]

    def __init__(
        self,
        width_mult: str = "0.5",
        height: int = 240,
        width: int = 320,
        history: int = 50,
        imu_dim: int = 6,
        out_dim: int = 10,
        target_names: Sequence[str] | None = None,
        img_channels: int = 2,
    ):
        super().__init__()
        if target_names is not None and len(target_names) != out_dim:
            raise ValueError(f"{len(target_names)} target names for out_dim {out_dim}")
        self.config = dict(
            width_mult=width_key(width_mult), height=int(height), width=int(width), history=int(history),
            imu_dim=int(imu_dim), out_dim=int(out_dim), img_channels=int(img_channels),
            target_names=list(target_names) if target_names is not None else None,
        )  # fmt: skip
        self.backbone = ShuffleNetV2Features(width_mult, in_channels=3)
        self.reduce1 = nn.Conv2d(self.backbone.out_channels, 16, 1)
        self.reduce2 = nn.Conv2d(16, img_channels, 1)
        fh, fw = ShuffleNetV2Features.feature_size(height, width)
        self.image_features = img_channels * fh * fw
        self.imu = HistoryEncoder(history, imu_dim, out_dim=128)
        self.fc1 = nn.Linear(self.image_features + 128, 128)
        self.fc2 = nn.Linear(128, 64)
        self.fc3 = nn.Linear(64, out_dim)
        self.register_buffer("target_mean", torch.zeros(out_dim))
        self.register_buffer("target_std", torch.ones(out_dim))
        self.frozen: list[str] = []  # names of layers kept frozen (and in eval mode) while fine-tuning

    # --- forward --------------------------------------------------------------------------------
    def preprocess(self, frames: torch.Tensor) -> torch.Tensor:
        """uint8 (or float in [0, 1]) ``[B, 3, H, W]`` -> normalised float."""
        exp = (3, self.config["height"], self.config["width"])
        if frames.dim() != 4 or tuple(frames.shape[1:]) != exp:
            raise ValueError(f"frames have shape {tuple(frames.shape)}, expected [B, {exp[0]}, {exp[1]}, {exp[2]}]")
        x = frames.float() / 255.0 if frames.dtype == torch.uint8 else frames.float()
        return (x - PIXEL_MEAN) / PIXEL_STD

    def image_embedding(self, frames: torch.Tensor) -> torch.Tensor:
        """``[B, 2 h w]`` spatial image features."""
        x = F.gelu(self.backbone(self.preprocess(frames)))
        x = F.gelu(self.reduce2(F.gelu(self.reduce1(x))))
        return x.flatten(1)

    def forward(self, frames: torch.Tensor, imu_history: torch.Tensor) -> torch.Tensor:
        """Predicted targets in z-scored units, ``[B, out_dim]``."""
        imu = self.imu(imu_history.float())  # checks its shape first: cheap
        x = torch.cat((self.image_embedding(frames), imu), -1)
        return self.fc3(F.gelu(self.fc2(F.gelu(self.fc1(x)))))

    def denormalize(self, pred: torch.Tensor) -> torch.Tensor:
        """z-scored prediction -> latent units (``pred * target_std + target_mean``)."""
        return pred * self.target_std + self.target_mean

    def set_target_stats(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        """Store the training runs' target mean / std (they travel with the checkpoint)."""
        self.target_mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
        self.target_std.copy_(torch.as_tensor(std, dtype=torch.float32))

    # --- fine-tuning ----------------------------------------------------------------------------
    def layers(self) -> list[tuple[str, nn.Module]]:
        """Modules that own parameters, in the order they act (the head's three Linears last)."""
        return [(n, m) for n, m in self.named_modules() if any(True for _ in m.parameters(recurse=False))]

    def train_last_layers(self, k: int | None) -> list[str]:
        """Make only the last ``k`` parametrised layers trainable (``None``: all); return their names.

        Frozen layers get ``requires_grad=False`` and stay in eval mode under :meth:`train`, so
        their BatchNorm statistics do not move either: they are left bit-identical.
        """
        layers = self.layers()
        if k is not None and not 1 <= k <= len(layers):
            raise ValueError(f"fine-tune layer count must be in [1, {len(layers)}], got {k}")
        keep = layers if k is None else layers[-k:]
        keep_names = {n for n, _ in keep}
        self.frozen = [n for n, _ in layers if n not in keep_names]
        for n, m in layers:
            for p in m.parameters(recurse=False):
                p.requires_grad_(n in keep_names)
        self.train(self.training)
        return [n for n, _ in keep]

    def train(self, mode: bool = True) -> "VisionPredictor":
        super().train(mode)
        if mode and self.frozen:
            mods = dict(self.named_modules())
            for n in self.frozen:
                mods[n].eval()
        return self


def make_vision_predictor(
    width_mult: str = "0.5",
    height: int = 240,
    width: int = 320,
    history: int = 50,
    target_names: Sequence[str] = (),
    **kw,
) -> VisionPredictor:
    """A :class:`VisionPredictor` predicting ``target_names`` (one output per name)."""
    names = list(target_names)
    return VisionPredictor(width_mult, height, width, history, out_dim=len(names), target_names=names, **kw)


def make_vision_module(predictor: VisionPredictor | None = None, **kw):
    """Wrap a predictor (or build one from ``kw``) as a ``TensorDictModule``.

    In keys ``FRAMES`` (uint8 ``[B, 3, H, W]``) and ``IMU_HISTORY`` (``[B, T, 6]``); out key
    ``CMS_PREDICTION`` (z-scored; ``module.module.denormalize`` gives latent units).
    """
    from tensordict.nn import TensorDictModule

    predictor = predictor if predictor is not None else make_vision_predictor(**kw)
    return TensorDictModule(predictor, in_keys=list(VisionPredictor.in_keys), out_keys=list(VisionPredictor.out_keys))


def fuse_conv_bn(conv: nn.Conv2d, bn: nn.BatchNorm2d) -> nn.Conv2d:
    """A conv equal to ``bn(conv(x))`` in eval mode."""
    fused = nn.Conv2d(
        conv.in_channels, conv.out_channels, conv.kernel_size, conv.stride, conv.padding,
        conv.dilation, conv.groups, bias=True,
    )  # fmt: skip
    scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
    with torch.no_grad():
        fused.weight.copy_(conv.weight * scale.reshape(-1, 1, 1, 1))
        bias = conv.bias if conv.bias is not None else torch.zeros_like(bn.running_mean)
        fused.bias.copy_((bias - bn.running_mean) * scale + bn.bias)
    return fused


def fused_for_inference(predictor: VisionPredictor) -> VisionPredictor:
    """A deep copy in eval mode with every Conv2d + BatchNorm2d pair folded into one conv."""
    model = copy.deepcopy(predictor).eval()

    def fold(seq: nn.Sequential) -> None:
        mods = list(seq)
        out, i = [], 0
        while i < len(mods):
            if isinstance(mods[i], nn.Conv2d) and i + 1 < len(mods) and isinstance(mods[i + 1], nn.BatchNorm2d):
                out.append(fuse_conv_bn(mods[i], mods[i + 1]))
                i += 2
            else:
                out.append(mods[i])
                i += 1
        for name in list(seq._modules):
            del seq._modules[name]
        for j, m in enumerate(out):
            seq.add_module(str(j), m)

    for m in list(model.modules()):
        if isinstance(m, nn.Sequential):
            fold(m)
    return model


def count_parameters(module: nn.Module) -> int:
    """Number of parameters (trainable or not)."""
    return sum(p.numel() for p in module.parameters())


def inference_model(predictor: VisionPredictor, channels_last: bool = True, jit: bool = False) -> nn.Module:
    """A deployable copy of ``predictor``: eval mode, BatchNorm folded, optionally channels-last and
    TorchScript-frozen (``torch.jit.freeze`` + ``optimize_for_inference``). Same inputs and outputs;
    call it under ``torch.inference_mode()``. Feed ``frames`` as they come: channels-last models
    convert them.
    """
    model = fused_for_inference(predictor)
    if channels_last:
        model = model.to(memory_format=torch.channels_last)
    if jit:
        h, w = model.config["height"], model.config["width"]
        ex = (
            torch.zeros(1, 3, h, w, dtype=torch.uint8),
            torch.zeros(1, model.config["history"], model.config["imu_dim"]),
        )
        with torch.no_grad():
            model = torch.jit.optimize_for_inference(torch.jit.freeze(torch.jit.trace(model, ex)))
    return model


# ----------------------------------------------------------------------------------------------
# CMS checkpoints: what the cms stage writes, what evaluation and export read
# ----------------------------------------------------------------------------------------------
CKPT_FORMAT = "torchloco.cms"
CKPT_VERSION = 1


def checkpoint_state(model: VisionPredictor, sample_cfg: SampleConfig, **extra) -> dict[str, Any]:
    """What a CMS checkpoint holds: model config + weights (target stats included), sample settings."""
    return {
        "format": CKPT_FORMAT,
        "version": CKPT_VERSION,
        "model_config": dict(model.config),
        "state_dict": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
        "target_mean": model.target_mean.cpu().clone(),
        "target_std": model.target_std.cpu().clone(),
        "sample_cfg": sample_cfg.to_dict(),
        **extra,
    }


def load_vision_checkpoint(path) -> tuple[VisionPredictor, SampleConfig, dict]:
    """Rebuild the predictor (weights and target stats) and its sample settings from a CMS checkpoint
    (``path`` may be ``pretrained:NAME``)."""
    from pathlib import Path

    from torchloco.data.samples import SampleConfig
    from torchloco.pretrained import resolve

    p = Path(resolve(path))
    if not p.is_file():
        raise FileNotFoundError(f"CMS checkpoint {str(p)!r} does not exist")
    try:
        state = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises several types for corrupt files
        raise ValueError(
            f"CMS checkpoint {str(p)!r} is corrupted or not a torch file ({type(err).__name__}: {err})"
        ) from err
    if not isinstance(state, dict) or state.get("format") != CKPT_FORMAT:
        raise ValueError(f"{p} is not a CMS vision checkpoint (expected format {CKPT_FORMAT!r})")
    if state.get("version") != CKPT_VERSION:
        raise ValueError(f"{p}: checkpoint version {state.get('version')!r}, this code reads {CKPT_VERSION}")
    model = VisionPredictor(**state["model_config"])
    model.load_state_dict(state["state_dict"])
    return model, SampleConfig(**state["sample_cfg"]), state
