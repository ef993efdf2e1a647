"""Contacts of a :class:`~torchloco.sim.simulator.Simulator`: the foot and body contact sensors, and
the count of substeps in which the solver dropped contacts or constraint rows (its capacities too small).

:class:`SimContacts` is mixed into the simulator and works on its model, solver and views.
"""

from __future__ import annotations

import torch
import warp as wp

import newton
from newton.sensors import SensorContact

# Bits of the solver's per-world overflow mask that mean something was dropped (contacts or constraint
# rows): MuJoCo Warp's NEFC, NJMAX_NNZ, BROADPHASE, NARROWPHASE, CCD, HFIELD, NVMAX, EPA_HORIZON and
# Newton's CONTACT_PIPELINE, SOLVER_NCONMAX. The iteration-limit bits (ITERATIONS, LS_ITERATIONS) drop nothing.
CAPACITY_OVERFLOW_BITS = (
    (1 << 0) | (1 << 1) | (1 << 2) | (1 << 3) | (1 << 4) | (1 << 5) | (1 << 7) | (1 << 8) | (1 << 16) | (1 << 17)
)
OVERFLOW_BIT_NAMES = {
    0: "nefc",
    1: "njmax_nnz",
    2: "broadphase",
    3: "narrowphase",
    4: "ccd",
    5: "hfield",
    7: "nvmax",
    8: "epa_horizon",
    16: "contact_pipeline",
    17: "nconmax",
}


@wp.kernel
def count_overflow_kernel(
    flags: wp.array(dtype=wp.int32), mask: int, bits: wp.array(dtype=wp.int32), substeps: wp.array(dtype=wp.int32)
):
    w = wp.tid()
    f = flags[w] & mask
    if f != 0:
        bits[w] = bits[w] | f
        substeps[w] = substeps[w] + 1


def overflow_names(bits: int) -> list[str]:
    """The capacities named by an overflow bitmask (:data:`OVERFLOW_BIT_NAMES`)."""
    return [name for b, name in OVERFLOW_BIT_NAMES.items() if bits & (1 << b)]


class SimContacts:
    """Contact sensors and the overflow count of the simulator's worlds (set up by its constructor)."""

    def _setup_contact_sensors(self) -> None:
        n, idx = self.num_worlds, self.idx
        B = idx.bodies_per_world
        feet = [w * B + b for w in range(n) for b in idx.foot_bodies]
        unknown = [b for b in self.spec.contact_bodies_allowed if b not in idx.body_names]
        if unknown:
            raise ValueError(
                f"robot {self.spec.name!r}: contact_bodies_allowed names {unknown}, which are not links "
                f"of its URDF; its links are {idx.body_names}"
            )
        allowed = set(idx.foot_bodies) | {idx.body_names.index(b) for b in self.spec.contact_bodies_allowed}
        others_local = [b for b in range(B) if b not in allowed]
        others = [w * B + b for w in range(n) for b in others_local]
        self._foot_sensor = SensorContact(self.model, sensing_bodies=feet, request_contact_attributes=False)
        self._body_sensor = SensorContact(self.model, sensing_bodies=others, request_contact_attributes=False)
        self._num_other_bodies = len(others_local)
        self.contact_link_names = tuple(idx.body_names[b] for b in others_local)
        kinds = (
            self._foot_sensor.solver_observable_kinds
            | self._body_sensor.solver_observable_kinds
            | {newton.solvers.SolverMuJoCo.ObservableKind.OVERFLOW}
        )
        self.contacts = newton.Contacts(
            self.solver.get_max_contact_count(),
            0,
            device=self.wp_device,
            requested_attributes=self.model.get_requested_contact_attributes(),
        )
        self._observables = self.solver.observables(contacts=self.contacts, kinds=kinds)
        self._foot_force = wp.to_torch(self._foot_sensor.total_force).view(n, 4, 3)
        self._body_force = wp.to_torch(self._body_sensor.total_force).view(n, len(others_local), 3)

    def _setup_overflow_count(self) -> None:
        """Count, per world, the physics substeps in which the solver dropped contacts or constraint rows
        (``njmax``/``nconmax`` too small), instead of MuJoCo Warp printing a line per world and substep."""
        kind = newton.solvers.SolverMuJoCo.ObservableKind.OVERFLOW
        self._overflow_only = self.solver.observables(kinds={kind})  # the other substeps: no contact export
        if self._observables is None:  # no contact sensors: the last substep needs no contact export either
            self._observables = self._overflow_only
        n = self.num_worlds
        self._overflow_bits = wp.zeros(n, dtype=wp.int32, device=self.wp_device)
        self._overflow_substeps = wp.zeros(n, dtype=wp.int32, device=self.wp_device)
        self.overflow_bits = wp.to_torch(self._overflow_bits)
        """Per world, the OR of the capacity-overflow bits since :meth:`clear_overflow` (``overflow_names``)."""
        self.overflow_substeps = wp.to_torch(self._overflow_substeps)
        """Per world, the physics substeps since :meth:`clear_overflow` in which something was dropped."""
        self.substeps_counted = 0
        """Physics substeps since :meth:`clear_overflow` (the same for every world)."""
        opt = getattr(getattr(self.solver, "mjw_model", None), "opt", None)
        if opt is not None and hasattr(opt, "warn_overflow"):
            opt.warn_overflow = 0  # counted here; the kernel printf would flood the logs

    def clear_overflow(self) -> None:
        """Restart the overflow count (:attr:`overflow_substeps`, :attr:`overflow_bits`)."""
        self.overflow_bits.zero_()
        self.overflow_substeps.zero_()
        self.substeps_counted = 0

    def overflow_share(self) -> float:
        """Share of world-substeps since :meth:`clear_overflow` in which the solver dropped something
        (one host sync). Above zero, raise ``njmax`` / ``nconmax`` (:class:`SimConfig`)."""
        if self.substeps_counted == 0:
            return 0.0
        return float(self.overflow_substeps.sum()) / (self.substeps_counted * self.num_worlds)

    @property
    def foot_force(self) -> torch.Tensor:
        """Total contact force on each foot [N], ``[N, 4, 3]``."""
        if self._foot_sensor is None:
            raise RuntimeError("contact sensors are disabled (SimConfig.contact_sensors = False)")
        return self._foot_force

    @property
    def foot_contact(self) -> torch.Tensor:
        """Foot touching the ground, ``[N, 4]`` bool (force above 1 N)."""
        return self.foot_force.norm(dim=-1) > 1.0

    @property
    def body_contact(self) -> torch.Tensor:
        """Some link that is not a foot touches something, ``[N]`` bool."""
        if self._body_sensor is None:
            raise RuntimeError("contact sensors are disabled (SimConfig.contact_sensors = False)")
        return self.body_contact_links.any(dim=-1)

    @property
    def body_contact_links(self) -> torch.Tensor:
        """Which non-foot links touch something, ``[N, L]`` bool, in the order of ``contact_link_names``."""
        if self._body_sensor is None:
            raise RuntimeError("contact sensors are disabled (SimConfig.contact_sensors = False)")
        return self._body_force.norm(dim=-1) > 1.0
