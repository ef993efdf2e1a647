"""Physics of a :class:`~torchloco.sim.simulator.Simulator`'s worlds changed after the model is built:
PD gains and motor strength, foot friction, trunk payload and COM (randomisation applies them).

:class:`SimDomain` is mixed into the simulator and writes its model's arrays; ``domain`` (host) keeps
the values in force.
"""

from __future__ import annotations

import torch
import warp as wp

import newton
from torchloco.sim.inplace import where_into
from torchloco.sim.randomization import DomainParams
from torchloco.sim.world_ids import as_ids


class SimDomain:
    """Gains, friction and masses of the simulator's worlds."""

    def apply_domain(self, world_ids, params: DomainParams, inertial: bool = True) -> None:
        """Set friction, motor strength and PD gains of some worlds, and (``inertial``) trunk payload and COM.

        Changing masses makes MuJoCo Warp recompute constants for every world (about 90 ms at 256
        worlds on one core), so callers that randomise often batch the inertial part
        (:meth:`apply_inertial`) while friction and gains apply at once (about 1 ms).
        """
        ids = as_ids(world_ids, self.num_worlds)
        if params.kp.shape != (len(ids), self.num_joints):
            raise ValueError(
                f"domain params for kp have shape {tuple(params.kp.shape)}; expected ({len(ids)}, {self.num_joints})"
            )
        if len(ids) == 0:
            return
        self.set_gains(ids, params.kp, params.kd, params.motor_strength)
        self.apply_friction(ids, params.friction)
        if inertial:
            self.apply_inertial(ids, params.payload, params.com_offset)

    def set_gains(self, world_ids, kp: torch.Tensor, kd: torch.Tensor, motor_strength: torch.Tensor) -> None:
        """PD gains and motor strength per joint ``[M, J]``: plain tensor writes, free to call every step."""
        ids = as_ids(world_ids, self.num_worlds)
        values = torch.stack([kp, kd, motor_strength]).to(torch.float32).cpu()
        dev_ids, dev_values = ids.to(self.device), values.to(self.device)  # one copy each to the device
        for i, name in enumerate(("kp", "kd", "motor_strength")):
            getattr(self, name)[dev_ids] = dev_values[i]
        self.record_gains(ids, *values)

    def set_gains_where(
        self, mask: torch.Tensor, kp: torch.Tensor, kd: torch.Tensor, motor_strength: torch.Tensor
    ) -> None:
        """:meth:`set_gains` for the worlds where ``mask`` (``[N]``, device) is true; values ``[N, J]`` on the
        device. No host synchronisation: the host record ``domain`` is updated by :meth:`record_gains`."""
        m1 = mask[:, None]
        for name, value in (("kp", kp), ("kd", kd), ("motor_strength", motor_strength)):
            where_into(getattr(self, name), m1, value)

    def record_gains(self, world_ids, kp: torch.Tensor, kd: torch.Tensor, motor_strength: torch.Tensor) -> None:
        """Note in ``domain`` (host) the gains that :meth:`set_gains_where` gave worlds ``world_ids``."""
        ids = as_ids(world_ids, self.num_worlds)
        for name, value in (("kp", kp), ("kd", kd), ("motor_strength", motor_strength)):
            getattr(self.domain, name)[ids] = value.to("cpu", torch.float32)

    def apply_friction(self, world_ids, friction: torch.Tensor) -> None:
        """Foot friction per world ``[M]`` (the terrain's is kept low: MuJoCo takes the larger of the two)."""
        ids = as_ids(world_ids, self.num_worlds)
        if len(ids) == 0:
            return
        self.domain.friction[ids] = friction.to(torch.float32).cpu()
        mu = wp.to_torch(self.model.shape_material_mu)
        starts = torch.as_tensor(self.scene.robot_shape_start)[ids]
        feet = torch.as_tensor(self.idx.foot_shapes)
        shape_ids = (starts[:, None] + feet[None, :]).flatten().to(mu.device)
        mu[shape_ids] = friction.to(mu.device, mu.dtype).repeat_interleave(len(feet))
        self.solver.notify_model_changed(newton.ModelFlags.SHAPE_PROPERTIES)
        self.domain_version += 1

    def apply_inertial(self, world_ids, payload: torch.Tensor, com_offset: torch.Tensor) -> None:
        """Trunk payload [kg] (inertia scaled with the mass) and COM offset [m] of some worlds."""
        ids = as_ids(world_ids, self.num_worlds)
        if len(ids) == 0:
            return
        self.domain.payload[ids] = payload.to(torch.float32)
        self.domain.com_offset[ids] = com_offset.to(torch.float32)
        bodies = ids * self.idx.bodies_per_world + self.idx.trunk_body
        base_mass = torch.as_tensor(self._base_mass)[bodies]
        mass = base_mass + payload.to(torch.float32)
        if (mass <= 0).any():
            raise ValueError(
                f"payload {payload.tolist()} makes a trunk mass <= 0 (bare trunk {float(base_mass[0]):.3f} kg)"
            )
        inertia = torch.as_tensor(self._base_inertia)[bodies] * (mass / base_mass)[:, None, None]
        com = torch.as_tensor(self._base_com)[bodies] + com_offset.to(torch.float32)
        views = {
            name: wp.to_torch(getattr(self.model, name))
            for name in ("body_mass", "body_inv_mass", "body_inertia", "body_inv_inertia", "body_com")
        }
        dev_bodies = bodies.to(views["body_mass"].device)
        views["body_mass"][dev_bodies] = mass.to(views["body_mass"].device)
        views["body_inv_mass"][dev_bodies] = (1.0 / mass).to(views["body_mass"].device)
        views["body_inertia"][dev_bodies] = inertia.to(views["body_mass"].device)
        views["body_inv_inertia"][dev_bodies] = torch.linalg.inv(inertia).to(views["body_mass"].device)
        views["body_com"][dev_bodies] = com.to(views["body_mass"].device)
        self.solver.notify_model_changed(newton.ModelFlags.BODY_INERTIAL_PROPERTIES)
        self.domain_version += 1

    def robot_mass(self) -> torch.Tensor:
        """Mass of each world's robot including any payload [kg], ``[N]`` (a zero-copy read)."""
        mass = wp.to_torch(self.model.body_mass).view(self.num_worlds, self.idx.bodies_per_world)
        return mass.sum(-1).to(self.device)
