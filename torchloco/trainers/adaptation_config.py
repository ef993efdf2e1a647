"""The adaptation stage's settings (``adaptation:`` in ``conf/stage/adaptation.yaml``), the teacher's
share of the robots over training, and the module that lets either the teacher or ``g_0`` drive each robot."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictModuleBase

from torchloco import keys
from torchloco.configutil import dataclass_from
from torchloco.modules.adaptation import AdaptationConfig


READOUT_PARTS = {**keys.EXTRINSICS_PARTS, **keys.BASE_VELOCITY_VALUES}
"""What ``adaptation.readout_parts`` may name: ``name: (start, end)`` in ``e_t``."""


@dataclass
class AdaptationTrainConfig:
    """``adaptation:`` in ``conf/stage/adaptation.yaml``."""

    model: AdaptationConfig = field(default_factory=AdaptationConfig)
    steps_per_env: int = 24
    """Control steps per robot per iteration."""
    epochs: int = 1
    minibatches: int = 4
    lr: float = 5e-3
    lr_step: int = 200
    """Iterations between learning-rate decays (released StepLR step size)."""
    lr_gamma: float = 0.1
    teacher_share: tuple[float, float] = (1.0, 0.0)
    """Share of robots acting on the teacher's latents at the start and at the end of the schedule."""
    teacher_share_frames: float = 0.2
    """Fraction of ``train.max_frames`` over which the share moves linearly from start to end (0: the end share at once)."""
    heldout_steps: int = 600
    """Control steps of the held-out rollout at the end (student in control, other seeds); 0: none."""
    latent_loss: float = 1.0
    """Weight of ``MSE(z) + MSE(gamma_t)`` against the teacher's latents (released: the only term)."""
    action_loss: float = 0.0
    """Weight of the MSE between the frozen head's mean actions on ``g_0``'s latents and on the teacher's:
    it weighs each latent error by how much it moves the action (0: off, as released)."""
    readout_loss: float = 0.0
    """Weight of an extra term on ``g_0``'s error in ``z`` along what ``z`` says of ``readout_parts``: the
    MSE between a linear readout of ``g_0``'s ``z`` and of the teacher's, the readout fit by least squares
    from the teacher's ``z`` to those parts of ``e_t`` (standardised) on each batch.
    ``MSE(z)`` weighs every direction of ``z`` alike; this weighs the ones that carry those parts (0: off,
    as released)."""
    readout_parts: tuple[str, ...] = ("yaw_rate",)
    """Parts of ``e_t`` the readout term reads (``keys.EXTRINSICS_PARTS`` or ``keys.BASE_VELOCITY_VALUES``)."""
    train_head: bool = False
    """Also train a copy of the teacher's actor head, on the action term only (needs ``action_loss`` > 0):
    behaviour cloning of the teacher's actions from ``g_0``'s estimates, so that the head can act on what
    ``g_0`` cannot tell apart, where the released stage keeps the teacher's head (false). The copy acts in
    the rollouts and goes into the export; the labels stay the frozen teacher's."""
    head_lr: float = 1e-4
    """Adam learning rate of the head copy (``train_head``), under the same StepLR as ``g_0``'s."""
    init_g0_from: str | None = None
    """Start ``g_0`` from the ``g_0`` of this adaptation checkpoint, its export or ``pretrained:NAME``
    (:mod:`~torchloco.trainers.adaptation_start`) instead of at random (null, as released): a lookahead
    teacher that kept a blind policy's encoders reads the latents that policy's ``g_0`` estimates."""

    def __post_init__(self) -> None:
        self.model = AdaptationConfig.from_mapping(self.model)
        for name in ("steps_per_env", "epochs", "minibatches", "lr_step"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"adaptation.{name} = {value!r}; expected an integer >= 1")
        if not (self.lr > 0 and 0 < self.lr_gamma <= 1):
            raise ValueError(
                f"adaptation.lr = {self.lr}, lr_gamma = {self.lr_gamma}; expected lr > 0 and 0 < lr_gamma <= 1"
            )
        share = tuple(float(v) for v in self.teacher_share)
        if len(share) != 2 or not all(0 <= v <= 1 for v in share):
            raise ValueError(f"adaptation.teacher_share = {list(self.teacher_share)}; expected [start, end] in [0, 1]")
        self.teacher_share = share
        if not 0 <= self.teacher_share_frames <= 1:
            raise ValueError(
                f"adaptation.teacher_share_frames = {self.teacher_share_frames}; expected a fraction in [0, 1]"
            )
        if not isinstance(self.heldout_steps, int) or self.heldout_steps < 0:
            raise ValueError(f"adaptation.heldout_steps = {self.heldout_steps!r}; expected an integer >= 0")
        weights = {"latent_loss": self.latent_loss, "action_loss": self.action_loss, "readout_loss": self.readout_loss}
        if not (all(w >= 0 for w in weights.values()) and sum(weights.values()) > 0):
            raise ValueError(
                "adaptation."
                + ", ".join(f"{k} = {v}" for k, v in weights.items())
                + "; expected weights >= 0, not all 0"
            )
        self.readout_parts = tuple(str(v) for v in self.readout_parts)
        unknown = [v for v in self.readout_parts if v not in READOUT_PARTS]
        if unknown or not self.readout_parts:
            raise ValueError(
                f"adaptation.readout_parts = {list(self.readout_parts)}; expected one or more of {list(READOUT_PARTS)}"
            )
        if self.train_head and not self.action_loss > 0:
            raise ValueError(
                f"adaptation.train_head = true with action_loss = {self.action_loss}: the head learns from the "
                "action term alone; set adaptation.action_loss > 0"
            )
        if not self.head_lr > 0:
            raise ValueError(f"adaptation.head_lr = {self.head_lr}; expected > 0")


def readout_columns(ac: AdaptationTrainConfig) -> list[int]:
    """Indices into ``e_t`` of ``ac.readout_parts``, in order."""
    return [i for name in ac.readout_parts for i in range(*READOUT_PARTS[name])]


def adaptation_train_config(node: Any) -> AdaptationTrainConfig:
    return dataclass_from(AdaptationTrainConfig, node, "adaptation config")


def teacher_share(ac: AdaptationTrainConfig, frames: int, max_frames: int) -> float:
    """The teacher's share of the robots after ``frames`` frames: linear from ``teacher_share[0]`` to
    ``[1]`` over the first ``teacher_share_frames`` of ``max_frames``, then constant."""
    start, end = ac.teacher_share
    span = ac.teacher_share_frames * max_frames
    if span <= 0:
        return end
    return start + (end - start) * min(1.0, frames / span)


class TeacherStudentMix(TensorDictModuleBase):
    """Overwrites the teacher's ``LATENT_Z`` / ``LATENT_GAMMA_NOW`` with ``g_0``'s on the robots that the
    student drives (``use_teacher`` False; shape of the env's batch, set by the trainer)."""

    def __init__(self, g0: TensorDictModule) -> None:
        super().__init__()
        self.g0 = g0
        self.in_keys = [keys.PROPRIO_HISTORY, keys.LATENT_Z, keys.LATENT_GAMMA_NOW]
        self.out_keys = [keys.LATENT_Z, keys.LATENT_GAMMA_NOW]
        self.use_teacher: torch.Tensor | None = None

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        z_s, g_s = self.g0.module(td.get(keys.PROPRIO_HISTORY))
        teacher = self.use_teacher
        if teacher is None:
            teacher = torch.zeros(td.batch_size, dtype=torch.bool, device=z_s.device)
        m = teacher.reshape(*td.batch_size, 1).to(z_s.device)
        td.set(keys.LATENT_Z, torch.where(m, td.get(keys.LATENT_Z), z_s))
        td.set(keys.LATENT_GAMMA_NOW, torch.where(m, td.get(keys.LATENT_GAMMA_NOW), g_s))
        return td
