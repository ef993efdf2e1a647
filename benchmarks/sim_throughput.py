"""Simulation throughput: control steps per second of torchloco's Newton core, and of native MuJoCo C
stepping the same robot model (same dt, substeps and core count) side by side.

    python benchmarks/sim_throughput.py --num-worlds 512 --processes 2 --terrain flat --seconds 20

``--num-worlds`` is per process (Warp runs CPU kernels on one thread: one process per core, and
many worlds per process to spread Warp's fixed per-step cost). The robots stand on the default
pose under PD control. The last line printed is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import sys
import tempfile
import time

TERRAINS = {
    "flat": {"flat": 1.0},
    "stairs": {"stairs_up": 0.5, "stairs_down": 0.5},
    "rough": {"rough": 1.0},
    "mixed": {"flat": 0.1, "stairs_up": 0.3, "stairs_down": 0.3, "incline_up": 0.1, "incline_down": 0.1, "rough": 0.1},
}


def _sim_config(args, seed: int):
    from torchloco.sim.config import SimConfig, TerrainConfig

    return SimConfig(
        num_worlds=args.num_worlds,
        device=args.device,
        physics_dt=args.dt,
        substeps=args.substeps,
        terrain=TerrainConfig(mix=TERRAINS[args.terrain]),
        contact_sensors=not args.no_contacts,
        seed=seed,
    )


def _worker(args, rank: int, barrier, queue) -> None:
    import torch

    torch.set_num_threads(1)
    from torchloco.sim.simulator import Simulator

    t0 = time.perf_counter()
    sim = Simulator(_sim_config(args, seed=rank))
    sim.reset(sim.all_worlds)
    for _ in range(5):  # compile kernels, capture the CUDA graph
        sim.step()
    if sim.wp_device.is_cuda:
        import warp as wp

        wp.synchronize_device(sim.wp_device)
    setup = time.perf_counter() - t0
    barrier.wait()
    steps, start = 0, time.perf_counter()
    while True:
        for _ in range(args.chunk):
            sim.step()
        steps += args.chunk
        if sim.wp_device.is_cuda:
            wp.synchronize_device(sim.wp_device)
        elapsed = time.perf_counter() - start
        if elapsed >= args.seconds:
            break
    exploded = int(sim.exploded().sum())
    queue.put(
        {
            "rank": rank,
            "steps": steps,
            "elapsed": elapsed,
            "setup_s": setup,
            "exploded": exploded,
            "trunk_z_mean": float(sim.base_pos[:, 2].mean()),
        }
    )


def run_newton(args) -> dict:
    ctx = mp.get_context("spawn")
    barrier, queue = ctx.Barrier(args.processes), ctx.Queue()
    if args.processes == 1:
        import threading

        barrier = threading.Barrier(1)
        import queue as q

        queue = q.Queue()
        _worker(args, 0, barrier, queue)
        results = [queue.get()]
    else:
        procs = [ctx.Process(target=_worker, args=(args, r, barrier, queue)) for r in range(args.processes)]
        for p in procs:
            p.start()
        results = [queue.get() for _ in procs]
        for p in procs:
            p.join()
    rate = sum(args.num_worlds * r["steps"] / r["elapsed"] for r in results)
    return {
        "control_steps_per_s": rate,
        "physics_steps_per_s": rate * args.substeps,
        "setup_s": max(r["setup_s"] for r in results),
        "exploded_worlds": sum(r["exploded"] for r in results),
        "trunk_z_mean": sum(r["trunk_z_mean"] for r in results) / len(results),
    }


def export_mjcf(args) -> tuple[str, str]:
    """The same robot and terrain as one MuJoCo model, with native position actuators as the PD."""
    import mujoco
    import newton
    from torchloco.robots import get_robot
    from torchloco.sim.config import SimConfig
    from torchloco.sim.scene import build_scene
    from torchloco.sim.terrain import box_layout, fractal_heightfield, sample_terrain
    import torch

    cfg = _sim_config(args, seed=0)
    cfg = SimConfig(**{**cfg.__dict__, "num_worlds": 1, "device": "cpu"})
    spec = get_robot(cfg.robot)
    params = sample_terrain(cfg.terrain, 1, torch.Generator().manual_seed(0))
    hfield = fractal_heightfield(cfg.terrain) if cfg.terrain.needs_heightfield else None
    origin = torch.tensor([[4.5, 0.0, 0.0]]) if hfield is not None else None
    scene = build_scene(cfg, spec, params, box_layout(params, cfg.terrain), hfield, origin)
    path = os.path.join(tempfile.mkdtemp(), "a1_scene.xml")
    newton.solvers.SolverMuJoCo(scene.model, save_to_mjcf=path, njmax=cfg.njmax, nconmax=cfg.nconmax)
    mj_spec = mujoco.MjSpec.from_file(path)
    mj_spec.option.timestep = args.dt
    for act in list(mj_spec.actuators):  # Newton's exported joint_f motors; the PD below replaces them
        mj_spec.delete(act)
    for name, limit in zip(spec.joint_names, scene.robot.torque_limits):
        joint = next(j for j in mj_spec.joints if j.name.endswith(name))
        act = mj_spec.add_actuator()
        act.name = f"pd_{name}"
        act.target = joint.name
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.set_to_position(kp=spec.kp, kv=spec.kd)
        act.forcelimited = True
        act.forcerange = [-limit, limit]
    return mj_spec.to_xml(), path


def run_mujoco_c(args) -> dict:
    import mujoco
    import numpy as np
    from mujoco import rollout
    from torchloco.robots import get_robot

    xml, _ = export_mjcf(args)
    model = mujoco.MjModel.from_xml_string(xml)
    spec = get_robot("a1")
    data = mujoco.MjData(model)
    qpos0 = data.qpos.copy()
    qpos0[2] = spec.start_height
    qpos0[7:] = spec.default_joint_q
    data.qpos[:] = qpos0
    nstate = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    state0 = np.empty(nstate)
    mujoco.mj_getState(model, data, state0, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    threads = args.mujoco_threads or args.processes
    nbatch = args.mujoco_worlds or args.num_worlds * args.processes
    nstep = 100
    control = np.tile(np.asarray(spec.default_joint_q), (nbatch, nstep, 1))
    datas = [mujoco.MjData(model) for _ in range(threads)]
    initial = np.tile(state0, (nbatch, 1))
    rollout.rollout(model, datas, initial, control[:, :10], persistent_pool=True)  # warm-up
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < args.seconds:
        state, _ = rollout.rollout(model, datas, initial, control, persistent_pool=True)
        initial = state[:, -1]
        steps += nstep
    elapsed = time.perf_counter() - start
    z = state[:, -1, 1 + 2]  # FULLPHYSICS starts with time, then qpos
    physics = nbatch * steps / elapsed
    return {
        "mujoco_c_physics_steps_per_s": physics,
        "mujoco_c_control_steps_per_s": physics / args.substeps,
        "mujoco_c_trunk_z_mean": float(z.mean()),
        "mujoco_c_threads": threads,
        "mujoco_c_worlds": nbatch,
    }


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--num-worlds", type=int, default=512, help="worlds per process")
    p.add_argument("--processes", type=int, default=1)
    p.add_argument("--terrain", choices=sorted(TERRAINS), default="flat")
    p.add_argument("--device", default="cpu")
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--dt", type=float, default=0.005, help="physics step [s]")
    p.add_argument("--substeps", type=int, default=2)
    p.add_argument("--chunk", type=int, default=10, help="control steps between clock reads")
    p.add_argument("--no-contacts", action="store_true", help="skip the contact sensors")
    p.add_argument("--skip-mujoco-c", action="store_true")
    p.add_argument("--mujoco-threads", type=int, default=0, help="MuJoCo C threads (default: --processes)")
    p.add_argument("--mujoco-worlds", type=int, default=0, help="MuJoCo C worlds (default: all worlds)")
    args = p.parse_args(argv)
    if args.num_worlds < 1 or args.processes < 1:
        p.error(f"--num-worlds and --processes must be >= 1 (got {args.num_worlds}, {args.processes})")
    result = {
        "settings": {k: v for k, v in vars(args).items()},
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "python": sys.version.split()[0]},
    }
    newton_res = run_newton(args)
    print(f"newton: {newton_res['control_steps_per_s']:.0f} control steps/s", file=sys.stderr)
    result.update(newton_res)
    if not args.skip_mujoco_c:
        mj = run_mujoco_c(args)
        result.update(mj)
        result["ratio_vs_mujoco_c"] = newton_res["control_steps_per_s"] / mj["mujoco_c_control_steps_per_s"]
        if mj["mujoco_c_threads"] != args.processes and args.device == "cpu":
            print("note: MuJoCo C used a different core count than Newton", file=sys.stderr)
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
