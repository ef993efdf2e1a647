"""A :class:`~torchloco.sim.simulator.Simulator`'s state as plain tensors, and its restoration, so that a
simulator built from the same config (and seed) steps on bit for bit as the one it was taken from.

What a step reads that the config does not fix: Newton's ``State`` and ``Control`` arrays, what MuJoCo
Warp carries across steps (the warm start and the applied-force and actuator buffers, the list that
``SolverMuJoCo.reset`` clears), the PD inputs, the contact-sensor outputs, the overflow counts, the
per-world terrain and physics (re-applied through the simulator's own setters, which rebuild what the
model and the solver derive from them) and the terrain generator. Everything else MuJoCo Warp holds is
recomputed from these inside each step.

Every array is written in place: the captured step graph keeps the addresses it was recorded with.
"""

from __future__ import annotations

import dataclasses

import torch
import warp as wp

from torchloco.sim.terrain import TerrainParams

__all__ = ["MJW_CARRIED", "load_sim_state", "sim_state"]

MJW_CARRIED = ("qpos", "qvel", "qacc_warmstart", "qfrc_applied", "xfrc_applied", "act", "ctrl", "time")
"""MuJoCo Warp data kept across steps (qpos/qvel are pushed from the Newton state each step anyway)."""

_SIM_TENSORS = ("joint_targets", "joint_torque", "kp", "kd", "motor_strength", "overflow_bits", "overflow_substeps")


def _arrays(obj) -> dict[str, wp.array]:
    return {k: v for k, v in vars(obj).items() if isinstance(v, wp.array) and not k.startswith("_")}


def _dump(arrays: dict[str, wp.array]) -> dict[str, torch.Tensor]:
    return {k: wp.to_torch(a).detach().cpu().clone() for k, a in arrays.items() if a.size}


def _fill(arrays: dict[str, wp.array], saved: dict[str, torch.Tensor], what: str) -> None:
    for k, value in saved.items():
        if k not in arrays:
            raise ValueError(f"simulator state has {what}.{k}, which this simulator lacks")
        view = wp.to_torch(arrays[k])
        if view.shape != value.shape:
            raise ValueError(f"simulator state {what}.{k} has shape {tuple(value.shape)}; here {tuple(view.shape)}")
        view.copy_(value)


def sim_state(sim) -> dict:
    """Everything of ``sim`` that a later step reads and its config does not fix (CPU tensors)."""
    data = sim.solver.mjw_data
    out = {
        "num_worlds": sim.num_worlds,
        "state": _dump(_arrays(sim.state)),
        "control": _dump(_arrays(sim.control)),
        "mjw_data": _dump({k: getattr(data, k) for k in MJW_CARRIED}),
        "tensors": {k: getattr(sim, k).detach().cpu().clone() for k in _SIM_TENSORS},
        "substeps_counted": int(sim.substeps_counted),
        "domain": {f: v.clone() for f, v in dataclasses.asdict(sim.domain).items()},
        "terrain": {f: v.clone() for f, v in dataclasses.asdict(sim.terrain).items()},
        "generator": sim.generator.get_state(),
    }
    if sim._foot_sensor is not None:
        out["sensors"] = {"foot": sim._foot_force.cpu().clone(), "body": sim._body_force.cpu().clone()}
    return out


def load_sim_state(sim, state: dict) -> None:
    """Restore what :func:`sim_state` took, into ``sim`` (built from the same config and seed)."""
    if int(state["num_worlds"]) != sim.num_worlds:
        raise ValueError(f"simulator state is for {state['num_worlds']} worlds; this simulator has {sim.num_worlds}")
    if sim.cfg.use_cuda_graph and (sim.wp_device.is_cuda or sim.cfg.cpu_graph) and sim._graph is None:
        sim._capture()  # recording resets the solver's buffers: record first, then restore them
    n = sim.num_worlds
    sim.set_terrain(torch.arange(n), TerrainParams(**{k: v.clone() for k, v in state["terrain"].items()}))
    dom = state["domain"]
    sim.apply_friction(torch.arange(n), dom["friction"])
    sim.apply_inertial(torch.arange(n), dom["payload"], dom["com_offset"])
    for f, v in dom.items():  # the host record, gains included (set on the device below)
        getattr(sim.domain, f).copy_(v)
    # the physics setters above notify the solver, which may refresh its data: the carried state comes last
    _fill(_arrays(sim.state), state["state"], "state")
    _fill(_arrays(sim.control), state["control"], "control")
    data = sim.solver.mjw_data
    _fill({k: getattr(data, k) for k in MJW_CARRIED}, state["mjw_data"], "mjw_data")
    for k, v in state["tensors"].items():
        getattr(sim, k).copy_(v)
    sim.substeps_counted = int(state["substeps_counted"])
    if "sensors" in state and sim._foot_sensor is not None:
        sim._foot_force.copy_(state["sensors"]["foot"])
        sim._body_force.copy_(state["sensors"]["body"])
    sim.generator.set_state(state["generator"])
    sim.domain_version += 1
