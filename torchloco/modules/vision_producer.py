"""The vision module ``g_i`` online: per-robot frame stack and IMU history, ``gamma_{t+dt}`` for the lookahead policy.

=====================  ==================================================  =====================================
module                 in_keys                                             out_keys
=====================  ==================================================  =====================================
:class:`VisionProducer` ``CAMERA_GRAY`` [H, W] uint8, ``CAMERA_IS_NEW`` [1],   ``LATENT_GAMMA_AHEAD`` [1] (latent units),
                        ``ROLL_PITCH`` [2], ``COMMAND`` [4],                   ``CMS_PREDICTION`` [D] (z-scored)
                        ``EPISODE_ID`` [1] (optional)
=====================  ==================================================  =====================================

It keeps, per robot (each row of the batch, however many leading dimensions it has):

* the last ``2k + 1`` camera frames (``k`` = ``frame_spacing``), pushed only on steps where
  ``CAMERA_IS_NEW`` is true, so that the stack ``[current, -k, -2k]`` is spaced in camera frames as
  :func:`torchloco.data.samples.make_samples` cuts it from a log (``keys.FRAMES``);
* the last ``history`` readings of ``[roll, pitch, command (4)]``, pushed every control step, the
  newest being this step's (``keys.IMU_HISTORY``: a training sample's history ends at the step its
  frame arrived).

``g_i`` runs only on the robots whose frame is new; between frames the policy reads the latest
prediction (the camera runs at 15 Hz, the controller at 100 Hz). A robot starts again when its
``EPISODE_ID`` changes (or after :meth:`VisionProducer.reset`): its first frame fills the whole
stack and its first reading the whole history (as :class:`~torchloco.envs.history.ProprioHistory`
does for ``g_0``: copies read as "standing still so far", zeros would be an unphysical jump), and
until that first frame arrives it writes the target mean (a z-scored prediction of 0). Rows never
share state, so a partial reset touches only the rows reset.

The output is in the units the lookahead policy reads: ``g_i`` predicts z-scored targets, and the
``gamma_ahead`` column is turned back with the target statistics stored in the predictor.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from torchloco import keys
from torchloco.modules.vision import VisionPredictor

IMU_WIDTH = 6
"""Values per history step: roll, pitch [rad] and the command (4)."""
RELEASED_CAMERA_RATE = 15.0
"""[Hz] The camera rate the released frame spacing (4: current, -4, -8) was chosen for."""


class VisionProducer(TensorDictModuleBase):
    """``g_i`` behind an online frame stack and IMU history; writes ``LATENT_GAMMA_AHEAD``.

    Args:
        predictor: a trained :class:`~torchloco.modules.vision.VisionPredictor` whose targets include
            ``gamma_ahead`` (its target statistics inside).
        frame_spacing: camera frames between the stacked frames (the checkpoint's ``sample_cfg``).
        camera_rate: [Hz] rate of the camera whose frames it was trained on (None: not recorded).
        source: where the predictor came from (for error messages).
    """

    def __init__(
        self,
        predictor: VisionPredictor,
        frame_spacing: int = 4,
        camera_rate: float | None = None,
        source: str = "the vision module",
    ) -> None:
        super().__init__()
        cfg = predictor.config
        names = cfg.get("target_names")
        if not names or "gamma_ahead" not in names:
            raise ValueError(
                f"{source} predicts {names}; the lookahead policy needs 'gamma_ahead' among its targets "
                "(train it with cms.vision.targets including gamma_ahead)"
            )
        if cfg["imu_dim"] != IMU_WIDTH:
            raise ValueError(
                f"{source} reads {cfg['imu_dim']} values per history step; expected {IMU_WIDTH} (roll, pitch, command)"
            )
        if not isinstance(frame_spacing, int) or isinstance(frame_spacing, bool) or frame_spacing < 1:
            raise ValueError(f"frame_spacing = {frame_spacing!r}; expected an integer >= 1 [camera frames]")
        self.predictor = predictor.eval()
        self.source = source
        self.column = names.index("gamma_ahead")
        self.height, self.width = int(cfg["height"]), int(cfg["width"])
        self.history = int(cfg["history"])
        self.frame_spacing = frame_spacing
        self.camera_rate = None if camera_rate is None else float(camera_rate)
        self.in_keys = [keys.CAMERA_GRAY, keys.CAMERA_IS_NEW, keys.ROLL_PITCH, keys.COMMAND, keys.EPISODE_ID]
        self.out_keys = [keys.LATENT_GAMMA_AHEAD, keys.CMS_PREDICTION]
        self._state: dict[str, torch.Tensor] | None = None

    @property
    def slots(self) -> int:
        """Frames kept per robot: the current one and ``2 * frame_spacing`` before it."""
        return 2 * self.frame_spacing + 1

    # --- checks ------------------------------------------------------------------------------------
    def check_camera(self, width: int, height: int, rate: float) -> None:
        """Raise a ValueError naming the values if a camera of ``width x height`` px at ``rate`` Hz is not
        the one the predictor was trained on (another size, or another time between stacked frames)."""
        if (int(height), int(width)) != (self.height, self.width):
            raise ValueError(
                f"{self.source} reads {self.height} x {self.width} frames (height x width); the camera "
                f"renders {int(height)} x {int(width)}: set env.camera.height={self.height} "
                f"env.camera.width={self.width}"
            )
        trained = self.camera_rate if self.camera_rate is not None else RELEASED_CAMERA_RATE
        if abs(float(rate) - trained) > 1e-6 * trained:
            k = self.frame_spacing
            raise ValueError(
                f"{self.source} stacks frames {k} apart at {trained:g} Hz ({k / trained:.3f} s); the camera "
                f"runs at {float(rate):g} Hz, where {k} frames span {k / float(rate):.3f} s: set "
                f"env.camera_rate={trained:g}"
            )

    # --- state -------------------------------------------------------------------------------------
    def reset(self, mask: torch.Tensor | None = None) -> None:
        """Restart the robots where ``mask`` (``[M]`` bool, or the batch's shape) is true, or all of them,
        at the next call (for a runtime that has no ``EPISODE_ID``)."""
        if self._state is None:
            return
        restart = self._state["restart"]
        if mask is None:
            restart.fill_(True)
        else:
            restart |= mask.reshape(-1).to(restart.device, torch.bool)

    def _ensure(self, rows: int, device: torch.device) -> dict[str, torch.Tensor]:
        st = self._state
        if st is not None and st["count"].shape[0] == rows and st["count"].device == device:
            return st
        # A new batch (another env, or one robot after many): every robot starts afresh.
        h, w, d = self.height, self.width, len(self.predictor.target_mean)
        self._state = st = {
            "frames": torch.zeros(rows, self.slots, h, w, dtype=torch.uint8, device=device),
            "count": torch.zeros(rows, dtype=torch.long, device=device),
            "imu": torch.zeros(rows, self.history, IMU_WIDTH, device=device),
            "episode": torch.full((rows,), -1, dtype=torch.long, device=device),
            "pred": torch.zeros(rows, d, device=device),
            "has_pred": torch.zeros(rows, dtype=torch.bool, device=device),
            "restart": torch.ones(rows, dtype=torch.bool, device=device),
        }
        return st

    def train(self, mode: bool = True) -> "VisionProducer":
        # An inference module: its BatchNorm statistics must not move when a policy around it is put
        # in training mode (fine-tuning trains the predictor itself, on logged samples).
        super().train(mode)
        self.predictor.eval()
        return self

    # --- forward -----------------------------------------------------------------------------------
    def _get(self, td: TensorDictBase, key) -> torch.Tensor:
        value = td.get(key, None)
        if value is None:
            name = key if isinstance(key, str) else "/".join(key)
            hint = " (turn the camera on: env.camera={width: W, height: H})" if key[0] == keys.CAMERA else ""
            raise KeyError(f"VisionProducer reads {name!r}, which the input lacks{hint}")
        return value

    @torch.no_grad()
    def forward(self, td: TensorDictBase) -> TensorDictBase:
        lead = td.batch_size
        m = lead.numel()
        gray = self._get(td, keys.CAMERA_GRAY)
        if tuple(gray.shape[-2:]) != (self.height, self.width):
            raise ValueError(
                f"{self.source} reads {self.height} x {self.width} frames (height x width); the camera "
                f"gave {tuple(gray.shape[-2:])}: set env.camera.height={self.height} env.camera.width={self.width}"
            )
        gray = gray.reshape(m, self.height, self.width)
        device = gray.device
        is_new = self._get(td, keys.CAMERA_IS_NEW).reshape(m).to(torch.bool)
        reading = torch.cat(
            [self._get(td, keys.ROLL_PITCH).reshape(m, 2), self._get(td, keys.COMMAND).reshape(m, 4)], -1
        ).float()
        st = self._ensure(m, device)
        restart = st["restart"].clone()
        st["restart"].zero_()
        episode = td.get(keys.EPISODE_ID, None)
        if episode is not None:
            episode = episode.reshape(m).to(device, torch.long)
            restart |= episode != st["episode"]
            st["episode"].copy_(episode)
        r3 = restart[:, None, None]
        st["imu"].copy_(
            torch.where(r3, reading[:, None].expand_as(st["imu"]), torch.cat([st["imu"][:, 1:], reading[:, None]], 1))
        )
        st["count"].masked_fill_(restart, 0)
        st["has_pred"].masked_fill_(restart, False)
        if bool(is_new.any()):
            rows = is_new.nonzero().flatten()
            frame = gray[rows][:, None]  # [R, 1, H, W]
            ring = st["frames"][rows]
            first = (st["count"][rows] == 0)[:, None, None, None]
            ring = torch.where(first, frame.expand_as(ring), torch.cat([ring[:, 1:], frame], 1))
            st["frames"][rows] = ring
            st["count"][rows] += 1
            s, k = self.slots - 1, self.frame_spacing
            stack = ring[:, [s, s - k, s - 2 * k]]  # current, -k, -2k: keys.FRAMES as the CMS samples hold it
            st["pred"][rows] = self.predictor(stack, st["imu"][rows]).to(st["pred"].dtype)
            st["has_pred"][rows] = True
        pred = torch.where(st["has_pred"][:, None], st["pred"], torch.zeros_like(st["pred"]))
        gamma = self.predictor.denormalize(pred)[:, self.column : self.column + 1]
        td.set(keys.LATENT_GAMMA_AHEAD, gamma.reshape(*lead, 1))
        td.set(keys.CMS_PREDICTION, pred.reshape(*lead, pred.shape[-1]))
        return td

    def extra_repr(self) -> str:
        return (
            f"frames {self.height}x{self.width}, spacing {self.frame_spacing}, history {self.history}, "
            f"camera_rate {self.camera_rate}"
        )
