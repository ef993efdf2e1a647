"""The reference policy of PPO's imitation term (``algo.imitation``): a frozen policy read from a
checkpoint, or a frozen copy of the run's own policy, taken when the curriculum's flat phase ends
(``reference=flat_phase``) or before its first update (``reference=start``: a run that starts as another
policy, such as the lookahead actor copied from the blind one, stays anchored to where it began), or the
policy ``train.init_from`` names as it was trained (``reference=init_from``). The copy is kept in the run's
checkpoints as ``imitation_anchor``."""

from __future__ import annotations

import copy
import dataclasses
from typing import Any, Callable

import torch

from torchloco.checkpoint import load_checkpoint
from torchloco.configutil import cfg_get
from torchloco.modules import freeze, make_models
from torchloco.objectives.ppo import PPOConfig
from torchloco.trainers.blind_start import load_blind_policy
from torchloco.trainers.ppo_update import PPOUpdate
from torchloco.trainers.teacher import Teacher

FLAT_PHASE = "flat_phase"
"""``algo.imitation.reference`` value: the run's own policy at the end of the curriculum's flat phase."""
START = "start"
"""``algo.imitation.reference`` value: the run's own policy before its first update."""
INIT_FROM = "init_from"
"""``algo.imitation.reference`` value: the policy ``train.init_from`` names, as it was trained. A blind
fine-tune with a ``model.mu_ignores`` its start was not trained with is held to the actions its start takes
with all of ``e_t`` (``start`` would hold it to the actions it takes through the new mask)."""
_ANCHOR_KEYS = ("imitation_anchor", "flat_anchor")  # the checkpoint entry; its former name


def flat_phase_end(cfg: Any) -> int:
    """Frames of the curriculum's flat phase (``env.curriculum.flat_steps``), checked for a flat-phase reference."""
    cur = cfg_get(cfg_get(cfg, "env"), "curriculum")
    flat = int(cfg_get(cur, "flat_steps", 0) or 0)
    if not cfg_get(cur, "enabled", False) or flat <= 0:
        raise ValueError(
            f"algo.imitation.reference={FLAT_PHASE!r} needs env.curriculum.enabled=true and "
            f"env.curriculum.flat_steps > 0 (got enabled={cfg_get(cur, 'enabled', False)}, flat_steps={flat})"
        )
    return flat


def without_imitation(algo: PPOConfig) -> PPOConfig:
    return dataclasses.replace(algo, imitation=dataclasses.replace(algo.imitation, enabled=False))


class ImitationReference:
    """What ``algo.imitation`` of the composed config ``cfg`` asks for. The constructor reads a reference
    checkpoint (a bad path fails before anything is built); :meth:`build` makes the frozen policy."""

    def __init__(self, algo: PPOConfig, cfg: Any, init: Teacher | None = None) -> None:
        self.algo = algo
        path = algo.imitation.reference if algo.imitation.enabled else None
        if algo.imitation.enabled and not path:
            raise ValueError(
                "algo.imitation.enabled needs algo.imitation.reference=PATH (a checkpoint of the reference policy),"
                f" {FLAT_PHASE!r} or {START!r}"
            )
        self.from_start = path == START
        """Whether the run's own policy before its first update is the reference."""
        self.flat_phase_end = flat_phase_end(cfg) if path == FLAT_PHASE else None
        """Frames at which the run's own policy becomes the reference (``None``: not a flat-phase reference)."""
        self.teacher = (init or self._init_policy(cfg)) if path == INIT_FROM else None
        """The policy of ``train.init_from`` (``reference=init_from``), frozen: ``init`` when the trainer has
        read it already (a fresh run), else read here (a resumed one)."""
        named = path and not self.copies_own_policy and self.teacher is None
        self.checkpoint = load_checkpoint(path) if named else None
        """The reference checkpoint's state (``None``: none named)."""
        self.anchor: dict[str, Any] | None = None
        """The copied policy's weights and frames, once copied (what checkpoints keep)."""
        self.policy: torch.nn.Module | None = None
        """The frozen reference policy, once there is one."""

    def build(
        self,
        model_cfg: dict,
        own: torch.nn.Module,
        device: torch.device,
        start_state: dict[str, torch.Tensor] | None = None,
        log_fn: Callable[[str], None] = print,
    ) -> PPOConfig:
        """Make the reference policy: the checkpoint's, or with ``reference=start`` a frozen copy of
        ``start_state`` (the policy a fresh run starts from; ``None`` when resuming: the checkpoint's copy
        comes back in :meth:`load_state_dict`). ``own`` is the run's policy as its loss runs it: a copy is a
        copy of that module (the student stage's loss runs its head alone). Returns the PPO settings to start
        with: a copy not taken yet adds the imitation term later (:meth:`anchor_policy`)."""
        self._model_cfg, self._own, self._device = model_cfg, own, device
        if self.teacher is not None:
            self.policy = self.teacher.models.policy.to(device)
        elif self.checkpoint is not None:
            self.policy = self._frozen(self.checkpoint)
        elif self.from_start and start_state is not None:
            self._copy(start_state, 0, log_fn)
        return self.algo if self.policy is not None or not self.copies_own_policy else without_imitation(self.algo)

    @staticmethod
    def _init_policy(cfg: Any) -> Teacher:
        source = cfg_get(cfg_get(cfg, "train"), "init_from", None)
        if not source:
            raise ValueError(
                f"algo.imitation.reference={INIT_FROM!r} needs train.init_from=PATH (the blind policy the run starts from)"
            )
        return load_blind_policy(source)

    @property
    def copies_own_policy(self) -> bool:
        """Whether the reference is a copy of the run's own policy (``start`` or ``flat_phase``), not a checkpoint."""
        return self.from_start or self.flat_phase_end is not None

    def _frozen(self, state: dict) -> torch.nn.Module:
        ref = make_models(state.get("model", self._model_cfg), lookahead=state["stage"] == "lookahead")
        ref.policy.load_state_dict(state["policy"])
        ref.policy.to(self._device)
        return freeze(ref.policy)

    def due(self, frames: int) -> bool:
        """Whether the flat phase has just ended at ``frames`` and its policy is not yet the reference."""
        return self.flat_phase_end is not None and self.anchor is None and frames >= self.flat_phase_end

    def anchor_policy(
        self, policy_state: dict[str, torch.Tensor], frames: int, update: PPOUpdate, log_fn: Callable[[str], None]
    ) -> None:
        """Make a frozen copy of the policy (``policy_state``) the reference of ``update`` from now on."""
        self._copy(policy_state, frames, log_fn)
        update.start_imitation(self.policy, self.algo)

    def _copy(self, policy_state: dict[str, torch.Tensor], frames: int, log_fn: Callable[[str], None]) -> None:
        self.policy = copy.deepcopy(self._own)
        self.policy.load_state_dict(policy_state)
        freeze(self.policy.to(self._device))
        self.anchor = {"policy": {k: v.detach().clone() for k, v in policy_state.items()}, "frames": int(frames)}
        why = "its start" if self.from_start else f"flat phase: the first {self.flat_phase_end:,}"
        log_fn(
            f"imitation: the policy at {frames:,} frames ({why}) is the reference from now on, "
            f"weight {self.algo.imitation.imitation_weight:g}, on the terrain kinds of env.imitation_kinds"
        )

    def state_dict(self) -> dict[str, Any]:
        """The checkpoint entries (``imitation_anchor`` once taken)."""
        return {_ANCHOR_KEYS[0]: self.anchor} if self.anchor is not None else {}

    def load_state_dict(self, state: dict[str, Any], update: PPOUpdate, log_fn: Callable[[str], None]) -> None:
        """A resumed run takes back the copy its checkpoint kept; a resumed run with a start reference whose
        checkpoint kept none is anchored where it resumes."""
        if not self.copies_own_policy:
            return
        saved = next((state[k] for k in _ANCHOR_KEYS if k in state), None)
        if saved is not None:
            self.anchor_policy(saved["policy"], saved["frames"], update, log_fn)
        elif self.from_start:  # the run's policy as just restored from the checkpoint
            self.anchor_policy(self._own.state_dict(), int(state["frames"]), update, log_fn)
