"""What each world gets at its next reset, drawn ahead of time.

A reset needs random draws per world (a command, its resampling time, the next randomisation time,
PD gains, motor strength, friction, payload, COM offset). Drawing them on the host at the reset means
the host must first learn which worlds are done, and then copy the draws to the device: two waits
for the GPU per step. Instead every world holds one set of draws in a device table; a reset takes
its row with a ``where`` (no host involved), and the host draws a fresh row for the worlds that used
theirs when it next synchronises anyway (every few control steps, see ``torchloco.envs.events.IntervalEvents.run_due``).

A world that resets twice before its row is redrawn (two episodes within a few steps) starts both
episodes with the same draws.
"""

from __future__ import annotations

import torch

from torchloco.envs.commands import next_resample, sample_commands
from torchloco.envs.config import EnvConfig
from torchloco.sim.randomization import DomainParams, sample_domain


def randomisation_period(every: int, m: int, generator: torch.Generator) -> torch.Tensor:
    """Steps until the next randomisation, ``every + U{0..10}`` (CPU, ``[m]``), as released."""
    return every + torch.randint(0, 11, (m,), generator=generator)


class ResetDraws:
    """Per-world reset draws, ``[N, D]`` on the host (the record) and on the device (what resets read)."""

    def __init__(
        self, cfg: EnvConfig, num_envs: int, num_joints: int, nominal_kp: float, nominal_kd: float, device: torch.device
    ):
        self.cfg, self.num_joints, self.device = cfg, num_joints, device
        self.nominal = (nominal_kp, nominal_kd)
        J = num_joints
        # Column layout: command (4), command period, randomisation period, kp, kd, strength (J each),
        # friction, payload, COM offset (3).
        self._cols: dict[str, slice] = {}
        start = 0
        for name, width in (
            ("command", 4),
            ("cmd_period", 1),
            ("rand_period", 1),
            ("kp", J),
            ("kd", J),
            ("motor_strength", J),
            ("friction", 1),
            ("payload", 1),
            ("com_offset", 3),
        ):
            self._cols[name] = slice(start, start + width)
            start += width
        self.host = torch.zeros(num_envs, start)
        self.table = torch.zeros(num_envs, start, device=device)

    def draw(self, ids: torch.Tensor, on_stairs: torch.Tensor, generator: torch.Generator) -> None:
        """New draws for worlds ``ids`` (CPU), whose terrain is stairs where ``on_stairs`` (CPU, ``[M]``)."""
        cfg, m = self.cfg, len(ids)
        if m == 0:
            return
        cmd = sample_commands(cfg.commands, on_stairs, generator)
        cmd_period = next_resample(cfg.commands, m, generator, "cpu")
        rand_period = randomisation_period(cfg.randomize_every, m, generator)
        dom = sample_domain(cfg.randomization, m, self.num_joints, generator, *self.nominal)
        rows = torch.cat(
            [
                cmd,
                cmd_period[:, None].float(),
                rand_period[:, None].float(),
                dom.kp,
                dom.kd,
                dom.motor_strength,
                dom.friction[:, None],
                dom.payload[:, None],
                dom.com_offset,
            ],
            -1,
        )
        self.host[ids] = rows
        packed = torch.cat([ids[:, None].float(), rows], -1).to(self.device)  # one copy to the device
        self.table[packed[:, 0].long()] = packed[:, 1:]

    def column(self, name: str) -> torch.Tensor:
        """One field of every world's draws on the device (a view)."""
        return self.table[:, self._cols[name]]

    def domain(self, ids: torch.Tensor) -> DomainParams:
        """The physics drawn for worlds ``ids`` (host)."""
        rows = self.host[ids]
        c = self._cols
        return DomainParams(
            friction=rows[:, c["friction"]][:, 0],
            payload=rows[:, c["payload"]][:, 0],
            com_offset=rows[:, c["com_offset"]],
            motor_strength=rows[:, c["motor_strength"]],
            kp=rows[:, c["kp"]],
            kd=rows[:, c["kd"]],
        )
