"""Rollouts of a policy: exactly N finished episodes shared between the envs (:func:`evaluate`) and one
robot recorded for pictures (:func:`record_episode`)."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from torchloco import keys
from torchloco.eval import metrics

VIEW_AHEAD = 3.0  # [m] shortest stretch of terrain the recording's views show


def _slim(td: TensorDictBase) -> TensorDict:
    """The entries the metrics read, from one step ``td`` (with ``"next"``), batch ``[M]``."""
    nxt = td.get(keys.NEXT)
    out = TensorDict({}, batch_size=td.batch_size, device=td.device)
    out.set(keys.COMMAND, td.get(keys.COMMAND))
    for k in (keys.DONE, keys.TERMINATED, keys.ODOMETRY, keys.BASE_LIN_VEL, keys.JOINT_TORQUE, keys.PROPRIO):
        out.set((keys.NEXT, *((k,) if isinstance(k, str) else k)), nxt.get(k))
    for key in (keys.TERRAIN_HEIGHT, keys.TERMINATION_CAUSE, keys.BASE_ANG_VEL):  # optional: not every env has them
        value = nxt.get(key, None)
        if value is not None:
            out.set((keys.NEXT, *key), value)
    return out


def episode_metrics(
    episodes: TensorDictBase, max_steps: int, dt: float, fraction: float = 0.99
) -> dict[str, torch.Tensor]:
    """Per-episode metrics ``[E]`` of ``episodes`` (``[E, max_steps]``, each row one episode from its start)."""
    return {
        "success": metrics.success(episodes, max_steps, fraction).float(),
        "time_to_fall": metrics.time_to_fall(episodes, max_steps),
        "distance": metrics.distance(episodes).float(),
        "vx_error": metrics.velocity_tracking_error(episodes).float(),
        "smoothness": metrics.smoothness(episodes).float(),
        "energy": metrics.energy(episodes, dt).float(),
        "episode_length": metrics.episode_length(episodes).float(),
        "fell": metrics.fell(episodes).float(),
        **(
            {"yaw_rate_error": metrics.yaw_rate_error(episodes).float()}
            if episodes.get((keys.NEXT, *keys.BASE_ANG_VEL), None) is not None
            else {}
        ),
        **(
            {"height_change": metrics.height_change(episodes).float()}
            if episodes.get((keys.NEXT, *keys.TERRAIN_HEIGHT), None) is not None
            else {}
        ),
        **(
            {"cause": metrics.termination_cause(episodes)}
            if episodes.get((keys.NEXT, *keys.TERMINATION_CAUSE), None) is not None
            else {}
        ),
    }


@torch.no_grad()
def evaluate(
    env: Any,
    policy: torch.nn.Module,
    episodes: int,
    max_steps: int,
    dt: float,
    fraction: float = 0.99,
    deterministic: bool = True,
) -> tuple[dict[str, torch.Tensor], int]:
    """Run ``policy`` on ``env`` until exactly ``episodes`` episodes have finished, shared between the envs.

    Env ``i`` of ``M`` counts its first ``episodes // M (+1 if i < episodes % M)`` episodes and then keeps
    stepping uncounted until the others are done. ``env`` must start every episode at step 0 and end it
    within ``max_steps`` (truncation). Returns per-episode tensors (:func:`episode_metrics` plus
    ``terrain_kind`` and ``env``) and the number of control steps simulated.
    """
    m = int(env.batch_size.numel())
    need = torch.tensor([episodes // m + (i < episodes % m) for i in range(m)])
    counted = torch.zeros(m, dtype=torch.long)
    t_ep = torch.zeros(m, dtype=torch.long)
    rows = torch.arange(m)
    buf: TensorDict | None = None
    parts: list[dict[str, torch.Tensor]] = []
    steps = 0
    exploration = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
    td = env.reset()
    with set_exploration_type(exploration):
        while bool((counted < need).any()):
            td = policy(td)
            td, nxt = env.step_and_maybe_reset(td)
            steps += 1
            flat = td.reshape(-1)
            slim = _slim(flat).cpu()
            if buf is None:
                buf = slim.unsqueeze(1).expand(m, max_steps).clone().zero_()
            if bool((t_ep >= max_steps).any()):
                raise RuntimeError(
                    f"an episode ran past {max_steps} steps without a done: the env must truncate "
                    f"at env.episode_length ({max_steps})"
                )
            buf[rows, t_ep] = slim
            t_ep += 1
            done = flat.get((keys.NEXT, keys.DONE)).reshape(m).cpu()
            take = done & (counted < need)
            if bool(take.any()):
                ids = take.nonzero().flatten()
                eps = buf[ids].clone()
                lengths = t_ep[ids]
                pad = torch.arange(max_steps)[None] >= lengths[:, None]
                eps[pad] = 0  # the rest of the row holds older episodes' steps
                part = episode_metrics(eps, max_steps, dt, fraction)
                kind = flat.get((keys.NEXT, keys.LOG, "terrain_kind"), None)
                part["terrain_kind"] = kind.reshape(m).cpu()[ids] if kind is not None else torch.full_like(ids, -1)
                part["env"] = ids
                parts.append(part)
            counted += done.long()
            t_ep[done] = 0
            td = nxt
    per = {k: torch.cat([p[k] for p in parts]) for k in parts[0]}
    return per, steps


@torch.no_grad()
def record_episode(env: Any, policy: torch.nn.Module, steps: int, deterministic: bool = True):
    """Run one robot (``env`` of batch ``[1]``, a :class:`~torchloco.envs.LocomotionEnv`) for at most
    ``steps`` control steps, stopping when its episode ends; returns a :class:`~torchloco.eval.render.Trace`."""
    from torchloco.eval.render import Trace

    if int(env.batch_size.numel()) != 1:
        raise ValueError(f"record_episode needs a one-robot env, got batch {tuple(env.batch_size)}")
    sim = env.sim
    trunk, feet, contact, vx, vx_cmd, frames, frame_steps = [], [], [], [], [], [], []
    fell = False
    exploration = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
    td = env.reset()
    with set_exploration_type(exploration):
        for t in range(steps):
            td = policy(td)
            cmd = float(td.get(keys.COMMAND).reshape(-1)[0])
            td = env.step(td)
            nxt = td.get(keys.NEXT)
            trunk.append(nxt.get(keys.BASE_POS).reshape(3).cpu().numpy())
            feet.append(sim.foot_pos.reshape(4, 3).cpu().numpy().copy())
            contact.append(nxt.get(keys.FOOT_CONTACT).reshape(4).cpu().numpy())
            vx.append(float(nxt.get(keys.BASE_LIN_VEL).reshape(-1)[0]))
            vx_cmd.append(cmd)
            if keys.CAMERA_GRAY in nxt.keys(include_nested=True) and bool(nxt.get(keys.CAMERA_IS_NEW).reshape(-1)[0]):
                frames.append(nxt.get(keys.CAMERA_GRAY)[0].cpu().numpy().copy())
                frame_steps.append(t)
            if bool(nxt.get(keys.DONE).reshape(-1)[0]):
                fell = bool(nxt.get(keys.TERMINATED).reshape(-1)[0])
                break
            td = step_mdp(td)
    trunk_a, feet_a = np.stack(trunk), np.stack(feet)
    # terrain under the path (profile for the side view) and around it (height map for the top view),
    # over at least VIEW_AHEAD metres from the start so that the terrain ahead shows even if the robot stands
    xs = np.concatenate([trunk_a[:, 0], feet_a[..., 0].ravel()])
    ys = np.concatenate([trunk_a[:, 1], feet_a[..., 1].ravel()])
    x0 = float(xs.min()) - 0.3
    x1 = max(float(xs.max()) + 0.5, x0 + VIEW_AHEAD)
    yc, half = float(np.median(trunk_a[:, 1])), max(float(np.abs(ys - np.median(trunk_a[:, 1])).max()) + 0.3, 0.6)
    y0, y1 = yc - half, yc + half
    px = np.linspace(x0, x1, 400)
    py = np.full_like(px, float(np.median(trunk_a[:, 1])))
    res = 0.02  # [m] height-map cell
    gx = np.arange(x0, x1, res)
    gy = np.arange(y0, y1, res)
    grid = np.stack(np.meshgrid(gx, gy), -1).reshape(-1, 2)
    pts = torch.as_tensor(
        np.concatenate([np.stack([px, py], -1), grid]), dtype=torch.float32, device=sim.all_worlds.device
    )
    heights = sim.height(sim.all_worlds[:1, None], pts[None]).reshape(-1).cpu().numpy()
    return Trace(
        trunk=trunk_a,
        feet=feet_a,
        contact=np.stack(contact).astype(bool),
        vx=np.array(vx),
        vx_cmd=np.array(vx_cmd),
        dt=float(sim.control_dt),
        profile_x=px,
        profile_z=heights[: len(px)],
        height_map=heights[len(px) :].reshape(len(gy), len(gx)),
        map_extent=(x0, x1, y0, y1),
        frames=frames,
        frame_steps=frame_steps,
        fell=fell,
    )
