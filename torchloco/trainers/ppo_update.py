"""One PPO update on a collected batch: GAE, ``epochs x minibatches`` clipped-PPO steps, the
observation normalisers. :class:`PPOUpdate` is what ``PPOTrainer.update`` runs; it needs no
environment, so a user's own loop (or ``benchmarks/ppo_update_bench.py``) can call it directly.

Two things keep a GPU busy here (the update is bound by the host, not by the small networks):

* the minibatches are cut from the keys the loss and the KL read, not from the whole batch
  (which also holds ``next``, sensors, reward terms: indexing those is wasted kernel launches);
* the per-minibatch diagnostics stay on the device and are read once at the end; only the
  adaptive learning rate reads a number per minibatch (its KL), as rsl_rl does, and that KL comes
  from the loss's own forward of the actor, not from a second one.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any

import torch
from tensordict import TensorDictBase

from torchloco import keys
from torchloco.modules import update_normalizers
from torchloco.modules.policy import GaussianHead
from torchloco.objectives.ppo import (
    PPOConfig,
    annotate_reference,
    compute_advantages,
    gaussian_kl,
    make_gae,
    make_ppo_loss,
    policy_kl,
    total_loss,
)
from torchloco.trainers.schedules import LRSchedule, make_lr_schedule

_BATCH_KEYS = (
    keys.ACTION,
    keys.SAMPLE_LOG_PROB,
    keys.ADVANTAGE,
    keys.VALUE_TARGET,
    keys.STATE_VALUE,
    keys.LOC,
    keys.SCALE,
)
"""What a PPO step reads besides the networks' inputs (``LOC``/``SCALE``: the behaviour policy, for the KL)."""


@dataclass
class PPOUpdate:
    """``update(batch) -> stats``: the PPO update of :mod:`torchloco.trainers.ppo`.

    Args:
        algo: the hyperparameters (epochs, minibatches, grad clipping, advantage normalisation).
        policy, value: the actor and critic TensorDictModules (their normalisers are updated last).
        gae: the advantage estimator (``make_gae``); loss: ``make_ppo_loss``'s module.
        optimizer, params, lr_schedule: the optimiser over ``params`` and its schedule.
        reference: the imitation term's reference policy (or ``None``).
        std_heads: Gaussian heads whose std floor is re-applied after every step.
        freeze_actor: while True only the critic learns (``train.critic_warmup_iterations``): the
            parameters of the actor alone get no step, its normalisers no update, and the adaptive
            learning rate does not move (with the actor unchanged its KL is 0, which would raise it).
    """

    algo: PPOConfig
    policy: torch.nn.Module
    value: torch.nn.Module
    gae: Any
    loss: torch.nn.Module
    optimizer: torch.optim.Optimizer
    params: list[torch.nn.Parameter]
    lr_schedule: LRSchedule
    reference: torch.nn.Module | None = None
    std_heads: list[torch.nn.Module] = field(default_factory=list)
    freeze_actor: bool = False

    @classmethod
    def build(
        cls,
        algo: PPOConfig,
        policy: torch.nn.Module,
        value: torch.nn.Module,
        device: torch.device | str = "cpu",
        reference: torch.nn.Module | None = None,
    ) -> "PPOUpdate":
        """The loss, GAE, Adam over the trainable parameters and the schedule of ``algo``."""
        loss = make_ppo_loss(policy, value, algo).to(device)
        params = list({id(p): p for p in [*policy.parameters(), *value.parameters()] if p.requires_grad}.values())
        optimizer = torch.optim.Adam(params, lr=algo.lr)
        heads = [m for m in policy.modules() if isinstance(m, GaussianHead)]
        return cls(
            algo,
            policy,
            value,
            make_gae(value, algo),
            loss,
            optimizer,
            params,
            make_lr_schedule(optimizer, algo),
            reference,
            heads,
        )

    def start_imitation(self, reference: torch.nn.Module, algo: PPOConfig) -> None:
        """From now on add ``algo``'s imitation term towards ``reference`` (e.g. when a curriculum's
        flat phase ends): the loss is rebuilt, the optimiser (over the same parameters) is kept."""
        if not algo.imitation.enabled:
            raise ValueError(
                "start_imitation: algo.imitation.enabled is false; expected the imitation settings to apply"
            )
        device = next(self.policy.parameters()).device
        self.algo, self.reference = algo, reference
        self.loss = make_ppo_loss(self.policy, self.value, algo).to(device)

    def _actor_only(self) -> list[torch.nn.Parameter]:
        """The trainable parameters of the actor that the critic does not share."""
        shared = {id(p) for p in self.value.parameters()}
        return [p for p in self.policy.parameters() if p.requires_grad and id(p) not in shared]

    def batch_keys(self) -> list:
        """The keys a minibatch needs: network inputs, PPO targets, imitation keys."""
        wanted = [*self.policy.in_keys, *self.value.in_keys, *_BATCH_KEYS]
        if self.reference is not None:
            wanted += self.algo.imitation.batch_keys()
        return list(dict.fromkeys(wanted))

    def loss_and_kl(self, mb: TensorDictBase) -> tuple[TensorDictBase, torch.Tensor | None]:
        """The loss module's output on ``mb`` and, for the adaptive schedule, the mean KL(behaviour ||
        current) on it, taken from the loss's own forward of the actor (the Gaussian head's output)
        instead of a second forward; ``None`` when the schedule needs no KL."""
        if not self.lr_schedule.needs_kl or self.freeze_actor:  # a frozen actor's KL is 0: the lr stays
            return self.loss(mb), None
        if len(self.std_heads) != 1:  # not a single Gaussian head: a separate forward
            return self.loss(mb), policy_kl(self.policy, mb)
        seen: list[tuple[torch.Tensor, torch.Tensor]] = []
        hook = self.std_heads[0].register_forward_hook(lambda module, args, output: seen.append(output))
        try:
            out = self.loss(mb)
        finally:
            hook.remove()
        loc, scale = seen[0]  # the surrogate's forward (the imitation term runs the actor again)
        return out, gaussian_kl(mb.get(keys.LOC), mb.get(keys.SCALE), loc.detach(), scale.detach()).mean()

    def __call__(self, batch: TensorDictBase) -> dict[str, float]:
        """GAE + ``epochs x minibatches`` PPO steps on ``batch`` (``[*B, T]``), then the normaliser update."""
        a = self.algo
        compute_advantages(self.gae, batch, normalize=a.normalize_advantage == "batch")
        full = batch.reshape(-1)
        if self.reference is not None:
            annotate_reference(self.reference, full, a.imitation.reference_key)
        flat = full.select(*self.batch_keys(), strict=False)
        n = flat.shape[0]
        mb_size = n // a.minibatches
        if mb_size < 1:
            raise ValueError(f"batch of {n} frames cannot be split into {a.minibatches} minibatches")
        on_device: dict[str, list[torch.Tensor]] = defaultdict(list)
        kl_sum = 0.0
        steps = 0
        frozen = self._actor_only() if self.freeze_actor else []
        for _ in range(a.epochs):
            perm = torch.randperm(n, device=flat.device)
            for i in range(a.minibatches):
                mb = flat[perm[i * mb_size : (i + 1) * mb_size]]
                out, kl_t = self.loss_and_kl(mb)
                loss = total_loss(out)
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                for p in frozen:
                    p.grad = None  # Adam skips a parameter without a gradient: no step, no moment update
                if kl_t is not None:  # the learning rate of this step follows this minibatch's KL
                    kl = kl_t.item()  # the schedule decides on the host
                    self.lr_schedule.step_minibatch(kl)
                    kl_sum += kl
                grad_norm = torch.nn.utils.clip_grad_norm_(self.params, a.max_grad_norm)
                self.optimizer.step()
                for head in self.std_heads:
                    head.project_()
                steps += 1
                on_device["loss"].append(loss.detach())
                on_device["grad_norm"].append(grad_norm.detach())
                for k, v in out.items():
                    if isinstance(k, str) and v.numel() == 1:
                        on_device[k].append(v.detach().reshape(()))
        if not self.freeze_actor:
            update_normalizers(self.policy, full)
        update_normalizers(self.value, full)
        names = list(on_device)
        means = torch.stack([torch.stack(on_device[k]).float().mean() for k in names]).tolist() if names else []
        stats = {f"train/{k}": m for k, m in zip(names, means)}
        if self.lr_schedule.needs_kl:
            stats["train/kl"] = kl_sum / max(steps, 1)
        stats["train/lr"] = self.lr_schedule.lr
        stats["train/actor_frozen"] = float(self.freeze_actor)
        stats["train/action_std"] = (
            float(torch.cat([h.std.detach() for h in self.std_heads]).mean()) if self.std_heads else math.nan
        )
        return stats
