"""What one env hands out after a physics step or a reset: observations, rewards and dones by key.

:func:`observe` assembles them from the simulator's state and the env's per-world state (the env's
step and reset passes call it; on a GPU each pass is replayed as one CUDA graph, so it reads and
writes tensors in place and never synchronises with the host). :class:`CameraFrames` adds the camera
at its own rate, :func:`to_tensordict` packs the result.

The env is typed by its base class here: naming :class:`~torchloco.envs.locomotion.LocomotionEnv`
would import it back (an import cycle).
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import EnvBase

from torchloco import keys
from torchloco.envs.observations import extrinsics, lookahead_points, proprioception, terrain_ahead, terrain_now
from torchloco.envs.rewards import RewardContext
from torchloco.envs.terminations import TerminationContext


def kinematics(sim) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Roll/pitch/yaw and body-frame linear and angular velocity, NaN-free (computed once a step)."""
    return (torch.nan_to_num(sim.rpy), torch.nan_to_num(sim.base_lin_vel_b), torch.nan_to_num(sim.base_ang_vel_b))


def observe(env: EnvBase, exploded: torch.Tensor, reset: bool = False, kin=None) -> dict:
    """All observation, reward and done tensors of ``env`` by key (camera frames are added outside).

    ``exploded``: ``[N]`` bool, worlds whose state blew up (``Simulator.exploded``); ``reset``: the pass
    after a reset (no reward, not done); ``kin``: :func:`kinematics` if the caller has computed it already.
    """
    cfg, st, sim = env.cfg, env._state, env.sim
    n, dev = cfg.num_envs, env.device
    rpy, lin_vel, ang_vel = kin if kin is not None else kinematics(sim)
    q = torch.nan_to_num(sim.joint_q)
    qd = torch.nan_to_num(sim.joint_qd)
    base_pos = torch.nan_to_num(sim.base_pos)
    foot_pos = torch.nan_to_num(sim.foot_pos)
    contact = sim.foot_contact if cfg.contact_sensors else torch.zeros(n, 4, dtype=torch.bool, device=dev)

    # One batched height query: trunk (1), feet (4), lookahead points (2 feet x 2 points per distance).
    distances = (cfg.lookahead, *cfg.lookahead_sweep)
    pts = [base_pos[:, None, :2], foot_pos[..., :2]]
    pts += [lookahead_points(foot_pos[..., :2], rpy[:, 2], d).reshape(n, 4, 2) for d in distances]
    heights = sim.height(env._world_ids[:, None], torch.cat(pts, 1))
    ground = heights[:, 0:1]
    foot_ground = heights[:, 1:5]
    ahead = [
        terrain_ahead(heights[:, 5 + 4 * i : 9 + 4 * i].reshape(n, 2, 2), cfg.terrain_dead_band)
        for i in range(len(distances))
    ]

    dom = env._domain_in_force  # payload, COM x/y, friction
    ext = extrinsics(contact, dom[:, 0], dom[:, 1:3], sim.motor_strength, dom[:, 3], st["filtered_vel"])
    proprio = proprioception(rpy[:, :2], q - sim.default_joint_q, qd, st["prev_action"], st["command"])

    on_stairs = env._on_stairs
    if reset:  # a fresh episode has no reward and is not over: skip those terms (half the pass)
        reward = torch.zeros(n, device=dev)
        terms = {name: torch.zeros(n, device=dev) for name in env.reward_fn.names}
        terminated = torch.zeros(n, dtype=torch.bool, device=dev)
        cause = torch.zeros(n, dtype=torch.long, device=dev)
    else:
        ctx = RewardContext(
            command=st["command"],
            lin_vel=lin_vel,
            ang_vel=ang_vel,
            joint_q=q,
            prev_joint_q=st["prev_joint_q"],
            joint_qd=qd,
            default_joint_q=sim.default_joint_q,
            torque=sim.joint_torque,
            foot_vel=torch.nan_to_num(sim.foot_vel),
            foot_contact=contact,
            on_stairs=on_stairs,
            downstairs=env._downstairs,
            roll_pitch=rpy[:, :2],
            trunk_height=base_pos[:, 2] - ground[:, 0],
        )
        reward, terms = env.reward_fn(ctx)
        cause = env.terminations(
            TerminationContext(
                rpy=rpy,
                trunk_height=ctx.trunk_height,
                on_stairs=on_stairs,
                exploded=exploded,
                body_contact=env.sim.body_contact if cfg.contact_sensors else None,
            )
        )
        terminated = cause != 0
        reward = torch.where(exploded, torch.zeros_like(reward), reward)
    truncated = (st["step"] >= cfg.episode_length) & ~terminated
    st["episode_return"] += reward[:, None]

    out = {
        keys.PROPRIO: proprio,
        **(
            {keys.PROPRIO_HISTORY: env._history.observe_reset(proprio) if reset else env._history.push(proprio)}
            if env._history is not None
            else {}
        ),
        keys.COMMAND: st["command"].clone(),
        keys.EXTRINSICS: ext,
        keys.TERRAIN_NOW: terrain_now(foot_ground, cfg.terrain_dead_band),
        keys.TERRAIN_AHEAD: ahead[0],
        keys.IMITATION_MASK: env._imitation[:, None].clone(),
        keys.ROLL_PITCH: rpy[:, :2],
        keys.BASE_LIN_VEL: lin_vel,
        keys.BASE_ANG_VEL: ang_vel,
        keys.BASE_POS: base_pos,
        keys.ODOMETRY: st["odometry"].clone(),
        keys.JOINT_TORQUE: sim.joint_torque.clone(),
        keys.FOOT_CONTACT: contact,
        keys.TIME: (st["step"].float() * sim.control_dt)[:, None],
        keys.EPISODE_ID: st["episode_id"][:, None].clone(),
        keys.TERRAIN_HEIGHT: ground,
        keys.EXPLODED: exploded[:, None],
        keys.TERMINATION_CAUSE: cause[:, None],
        (keys.LOG, "episode_return"): st["episode_return"].clone(),
        (keys.LOG, "episode_length"): st["step"][:, None].clone(),
        (keys.LOG, "terrain_kind"): env._kind[:, None].clone(),
    }
    if cfg.lookahead_sweep:
        out[keys.TERRAIN_AHEAD_SWEEP] = torch.stack(ahead[1:], 1)
    for name, value in terms.items():
        out[(*keys.REWARD_TERMS, name)] = value[:, None]
    out[keys.REWARD] = reward[:, None]  # zero after a reset: kept so both passes share one layout
    out[keys.TERMINATED] = terminated[:, None]
    out[keys.TRUNCATED] = truncated[:, None]
    out[keys.DONE] = (terminated | truncated)[:, None]
    return out


def to_tensordict(out: dict, batch_size: torch.Size, device: torch.device) -> TensorDictBase:
    """``out`` (keys: strings or tuples of nested names) as one TensorDict.

    Built from nested dicts without TensorDict's per-key checks (a sixth of the cost of ~70 ``set``
    calls, which showed in the per-step overhead): every value is the env's own, on the device and
    batched ``[N, ...]``.
    """
    nested: dict = {}
    for k, v in out.items():
        if isinstance(k, str):
            nested[k] = v
            continue
        node = nested
        for part in k[:-1]:
            node = node.setdefault(part, {})
        node[k[-1]] = v
    return TensorDict._new_unsafe(nested, batch_size=batch_size, device=device)


class CameraFrames:
    """The camera frames of ``env``'s worlds, rendered again only when the camera clock ticks."""

    def __init__(self, env: EnvBase):
        self.env = env
        self._clock = -1
        self._frames: dict[str, torch.Tensor] = {}

    def __call__(self) -> dict:
        """Frames by key; ``is_new`` tells whether they were rendered for this step."""
        env = self.env
        # One clock for the whole batch: every world gets a frame at the camera rate, so rendering
        # (far costlier than physics) happens at 15 Hz however the episodes are staggered.
        clock = int(env.events.steps_taken * env.sim.control_dt * env.cfg.camera_rate)
        fresh = clock != self._clock or not self._frames
        if fresh:
            frames = env.sim.camera.render()
            self._frames = {k: v.to(env.device) for k, v in frames.items()}
            self._clock = clock
        is_new = torch.full((env.cfg.num_envs,), fresh, dtype=torch.bool, device=env.device)
        return {
            keys.CAMERA_GRAY: self._frames["gray"].clone(),
            keys.CAMERA_DEPTH: self._frames["depth"].clone(),
            keys.CAMERA_IS_NEW: is_new[:, None],
        }
