"""One DAgger iteration of the adaptation stage (:mod:`torchloco.trainers.adaptation`): the teacher's latents on
the states visited as labels, ``MSE(z) + MSE(gamma_t)`` (and, with ``adaptation.action_loss``, the head's mean
actions on ``g_0``'s latents against the teacher's; with ``adaptation.readout_loss``, the error in ``z`` along
what ``z`` says of chosen parts of ``e_t``), one optimiser pass over the batch."""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule

from torchloco import keys
from torchloco.modules.adaptation import AdaptationNet
from torchloco.trainers.adaptation_config import AdaptationTrainConfig, readout_columns


@torch.no_grad()
def fit_readout(z: torch.Tensor, parts: torch.Tensor, ridge: float = 1e-3) -> tuple[torch.Tensor, float]:
    """Least squares from ``z [N, Z]`` to ``parts [N, P]``, each standardised: the map ``[Z, P]`` (without
    its offset, which cancels in a difference of two ``z``) and the fit's R^2, mean over the parts."""
    z, y = z.double(), parts.double()
    zc = z - z.mean(0)
    yc = (y - y.mean(0)) / y.std(0).clamp_min(1e-6)
    a = zc.T @ zc / len(z) + ridge * torch.eye(z.shape[1], dtype=z.dtype, device=z.device)
    w = torch.linalg.solve(a, zc.T @ yc / len(z))
    r2 = 1.0 - (yc - zc @ w).pow(2).mean(0) / yc.var(0, unbiased=False).clamp_min(1e-12)
    return w.float(), float(r2.mean())


class DaggerUpdate:
    """Fits ``net`` (``g_0``'s network) to the frozen ``labels`` encoder's latents; ``head``: the head that acts
    (the teacher's, or its trainable copy), ``teacher_head``: the teacher's own, which makes the action labels."""

    def __init__(
        self,
        net: AdaptationNet,
        head: TensorDictModule,
        teacher_head: TensorDictModule,
        labels: TensorDictModule,
        optimizer: torch.optim.Optimizer,
        lr_schedule: torch.optim.lr_scheduler.LRScheduler,
        ac: AdaptationTrainConfig,
    ) -> None:
        self.net, self.head, self.teacher_head, self.labels = net, head, teacher_head, labels
        self.optimizer, self.lr_schedule, self.ac = optimizer, lr_schedule, ac
        self.readout_columns = readout_columns(ac)
        """Where ``adaptation.readout_parts`` lie in ``e_t`` (read once, not on every batch)."""

    @torch.no_grad()
    def targets(self, flat: TensorDictBase) -> TensorDict:
        """The teacher's latents on the visited states (never the mixed ones the head acted on), with the
        head's other inputs and, when the action loss is on, the teacher's mean action ``LOC``."""
        head_keys = [k for k in self.teacher_head.in_keys if k not in (keys.LATENT_Z, keys.LATENT_GAMMA_NOW)]
        td = TensorDict({k: flat.get(k) for k in self.labels.in_keys}, batch_size=flat.batch_size, device=flat.device)
        self.labels(td)
        for k in head_keys:
            if k not in td.keys(True, True):
                td.set(k, flat.get(k))
        if self.ac.action_loss > 0:
            td.set(keys.LOC, self.head_loc(td, td.get(keys.LATENT_Z), td.get(keys.LATENT_GAMMA_NOW)))
        return td

    def head_loc(
        self, td: TensorDictBase, z: torch.Tensor, g: torch.Tensor, head: TensorDictModule | None = None
    ) -> torch.Tensor:
        """``head``'s mean action (default: the teacher's frozen head) on ``td``'s other inputs and the latents
        ``z``, ``g`` (differentiable in them)."""
        head = self.teacher_head if head is None else head
        inp = TensorDict(
            {k: td.get(k) for k in head.in_keys if k not in (keys.LATENT_Z, keys.LATENT_GAMMA_NOW)},
            batch_size=td.batch_size,
            device=td.device,
        )
        inp.set(keys.LATENT_Z, z)
        inp.set(keys.LATENT_GAMMA_NOW, g)
        return head(inp).get(keys.LOC)

    @torch.no_grad()
    def errors(self, hist: torch.Tensor, z: torch.Tensor, g: torch.Tensor, chunk: int = 65536) -> tuple[float, float]:
        se_z = se_g = 0.0
        for i in range(0, hist.shape[0], chunk):
            pz, pg = self.net(hist[i : i + chunk])
            se_z += float(((pz - z[i : i + chunk]) ** 2).mean(-1).sum())
            se_g += float(((pg - g[i : i + chunk]) ** 2).mean(-1).sum())
        n = max(hist.shape[0], 1)
        return se_z / n, se_g / n

    def __call__(self, batch: TensorDictBase) -> dict[str, float]:
        """Fit ``g_0`` to the teacher's latents on ``batch``. ``mse_*``: the error on the first minibatch
        before any step on this batch (states ``g_0`` was not trained on); ``train_mse_*``: the last minibatch's."""
        flat = batch.reshape(-1)
        hist = flat.get(keys.PROPRIO_HISTORY)
        targets = self.targets(flat)
        z, g = targets.get(keys.LATENT_Z), targets.get(keys.LATENT_GAMMA_NOW)
        if self.ac.readout_loss > 0:  # refit on every batch: the states visited move as g_0 takes over
            readout, readout_r2 = fit_readout(z, flat.get(keys.EXTRINSICS)[..., self.readout_columns])
        n = hist.shape[0]
        mb = max(1, n // self.ac.minibatches)
        fresh: tuple[float, float] | None = None
        loss_z = loss_g = torch.zeros((), device=hist.device)
        self.net.train()
        for _ in range(self.ac.epochs):
            perm = torch.randperm(n, device=hist.device)
            for i in range(self.ac.minibatches):
                idx = perm[i * mb : (i + 1) * mb]
                pz, pg = self.net(hist[idx])
                loss_z = torch.nn.functional.mse_loss(pz, z[idx])
                loss_g = torch.nn.functional.mse_loss(pg, g[idx])
                if fresh is None:
                    fresh = (loss_z.item(), loss_g.item())
                loss = self.ac.latent_loss * (loss_z + loss_g)
                if self.ac.action_loss > 0:
                    part = targets[idx]
                    loc = self.head_loc(part, pz, pg, self.head)
                    loss_a = torch.nn.functional.mse_loss(loc, part.get(keys.LOC))
                    loss = loss + self.ac.action_loss * loss_a
                    action_err = loss_a.detach()
                if self.ac.readout_loss > 0:
                    loss_r = ((pz - z[idx]) @ readout).pow(2).mean()
                    loss = loss + self.ac.readout_loss * loss_r
                    readout_err = loss_r.detach()
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                self.optimizer.step()
                loss_z, loss_g = loss_z.detach(), loss_g.detach()
        self.lr_schedule.step()
        self.net.eval()
        out = {
            "mse_z": fresh[0],
            "mse_gamma": fresh[1],
            "train_mse_z": loss_z.item(),
            "train_mse_gamma": loss_g.item(),
            "lr": float(self.optimizer.param_groups[0]["lr"]),
        }
        if self.ac.action_loss > 0:
            out["train_mse_action"] = float(action_err)
        if self.ac.readout_loss > 0:
            out["train_mse_readout"] = float(readout_err)
            out["readout_r2"] = readout_r2
        return out
