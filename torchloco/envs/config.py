"""Configuration of :class:`~torchloco.envs.locomotion.LocomotionEnv`: dataclasses, buildable from Hydra."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Mapping

from torchloco.sim.config import CameraConfig, SimConfig, TerrainConfig
from torchloco.sim.randomization import RandomizationConfig
from torchloco.sim.terrain import TERRAIN_KINDS
from torchloco.checkpoint import ACTUATION_KEYS, canonical_action_scale, canonical_actuation
from torchloco.configutil import dataclass_from, to_container


def _check(cond: bool, msg: str) -> None:
    if not cond:
        raise ValueError(msg)


def flat_share(mix: Mapping[str, float]) -> float:
    """Share of the worlds that a terrain mix puts on flat ground (weights need not sum to 1)."""
    total = sum(float(w) for w in mix.values())
    return float(mix.get("flat", 0.0)) / total if total > 0 else 0.0


@dataclass
class CommandConfig:
    """Velocity commands (released ranges by default; ``CommandConfig.paper()`` for the paper's)."""

    slow_prob: float = 0.2
    """Probability of a slow command (the released code's standing / pushing phase)."""
    slow_vx: tuple[float, float] = (0.0, 0.15)  # [m/s]
    vx: tuple[float, float] = (0.35, 0.55)  # [m/s]
    wz: tuple[float, float] = (-0.4, 0.4)  # [rad/s]
    stairs_vx: tuple[float, float] = (0.4, 0.5)  # [m/s]
    stairs_wz: tuple[float, float] = (-0.2, 0.2)  # [rad/s]
    resample_every: int = 300
    """Commands are resampled every ``resample_every + U(0, resample_jitter)`` control steps."""
    resample_jitter: int = 50
    stairs_heading_gain: float = 1.0
    """Ours: on stairs and inclines the yaw-rate command holds the heading of the course,
    ``wz = clip(-gain * yaw, stairs_wz)`` every step. The released random yaw rates (``0``) turn a
    robot that obeys them past the released ``|yaw| > 0.5`` termination within seconds: measured,
    it ended 30% of the down-stairs episodes of a GPU policy. [1/s]"""

    def __post_init__(self) -> None:
        _check(
            self.stairs_heading_gain >= 0,
            f"commands.stairs_heading_gain = {self.stairs_heading_gain}; expected >= 0 (0: the released random yaw rates)",
        )
        _check(0 <= self.slow_prob <= 1, f"commands.slow_prob = {self.slow_prob}; expected a probability in [0, 1]")
        for name in ("slow_vx", "vx", "wz", "stairs_vx", "stairs_wz"):
            lo, hi = (float(v) for v in getattr(self, name))
            _check(lo <= hi, f"commands.{name} = {(lo, hi)}; expected low <= high")
            setattr(self, name, (lo, hi))
        _check(
            self.resample_every >= 1 and self.resample_jitter >= 0,
            f"commands.resample_every = {self.resample_every}, resample_jitter = {self.resample_jitter}; expected >= 1, >= 0",
        )

    @classmethod
    def paper(cls) -> "CommandConfig":
        return cls(slow_prob=0.0, vx=(0.0, 0.5), wz=(-0.4, 0.4), stairs_vx=(0.0, 0.5), stairs_wz=(-0.4, 0.4))


@dataclass
class TerminationConfig:
    """Early termination (released rules); thresholds per terrain family."""

    body_contact: bool = True
    """Any contact of a link that is not a foot."""
    max_roll: float = 0.6  # [rad]
    max_pitch_flat: float = 0.2  # [rad]
    max_pitch_stairs: float = 0.8  # [rad]
    min_height_flat: float = 0.24  # [m] trunk above terrain
    min_height_stairs: float = 0.10  # [m]
    max_yaw_stairs: float = 0.5  # [rad]


@dataclass
class CurriculumConfig:
    """Terrain as a function of collected steps: flat first, then stairs rising level by level."""

    enabled: bool = False
    flat_steps: int = 20_000_000
    """Steps of flat-only terrain (the paper: 500 M)."""
    level_steps: int = 5_000_000
    """Steps per stair-height level (the paper: 100 M)."""
    levels: tuple[float, ...] = (0.10, 0.13, 0.16, 0.19, 0.21, 0.23)
    """Highest riser [m] at each level (released: 0.10, 0.13, ..., 0.23)."""
    min_height: float = 0.10
    flat_fraction: float | None = None
    """Share of the worlds kept flat once stairs begin (against forgetting). ``None``: the flat share
    of ``terrain.mix`` (its ``flat`` weight over the sum of its weights; 0 when it lists no flat),
    so the stairs and mixed presets keep the released 10%. Set, it must agree with a mix that lists
    ``flat`` (checked by :class:`EnvConfig`)."""
    mode: str = "frames"
    """``frames``: every world's level follows the collected steps (the paper's schedule).
    ``performance``: after the flat phase each world has its own level, raised when its robot walked
    ``promote_distance`` in an episode and lowered when it covered less than ``demote_fraction`` of
    the distance it was commanded (game-inspired, as in Rudin et al. 2022; ``level_steps`` unused)."""
    promote_distance: float = 2.5
    """[m] along the heading in one episode (the first riser is 0.8 m ahead; 8 treads of 0.3-0.6 m follow)."""
    demote_fraction: float = 0.5
    init_max_level: int = 0
    """``performance`` mode: each world starts the stairs phase at a level drawn uniformly from
    ``0..init_max_level`` (as in Rudin et al. 2022). A world's level moves once per episode, so with
    all worlds at level 0 a run needs as many episodes per world as levels to climb, however large
    the batch; a spread start shows higher risers from the first stair episode, and worlds that
    cannot manage them step down after a short (fallen) episode."""

    def __post_init__(self) -> None:
        _check(
            0 <= self.init_max_level < len(self.levels),
            f"curriculum.init_max_level = {self.init_max_level}; expected 0 <= level < {len(self.levels)} (levels {tuple(self.levels)})",
        )
        _check(
            self.mode in ("frames", "performance"),
            f"curriculum.mode = {self.mode!r}; expected 'frames' or 'performance'",
        )
        _check(
            self.promote_distance > 0 and 0 <= self.demote_fraction <= 1,
            f"curriculum.promote_distance = {self.promote_distance}, demote_fraction = {self.demote_fraction}; "
            "expected > 0 [m] and in [0, 1]",
        )
        _check(
            self.flat_steps >= 0 and self.level_steps >= 1,
            f"curriculum.flat_steps = {self.flat_steps}, level_steps = {self.level_steps}; expected >= 0 and >= 1",
        )
        self.levels = tuple(float(v) for v in self.levels)
        _check(
            len(self.levels) >= 1 and all(v >= self.min_height for v in self.levels),
            f"curriculum.levels = {self.levels}; expected heights >= min_height = {self.min_height}",
        )
        _check(
            self.flat_fraction is None or 0 <= self.flat_fraction <= 1,
            f"curriculum.flat_fraction = {self.flat_fraction}; expected in [0, 1] or None (the flat share of terrain.mix)",
        )


_NESTED = {
    "terrain": TerrainConfig,
    "commands": CommandConfig,
    "terminations": TerminationConfig,
    "curriculum": CurriculumConfig,
    "randomization": RandomizationConfig,
    "camera": CameraConfig,
}


@dataclass
class EnvConfig:
    """Everything that defines the task. ``EnvConfig.from_mapping(hydra_cfg.env)`` builds it from Hydra."""

    num_envs: int = 64
    device: str = "cpu"
    seed: int = 0
    robot: Any = "a1"
    physics_dt: float = 0.005
    substeps: int = 2
    episode_length: int = 1200
    """Control steps before truncation."""
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    commands: CommandConfig = field(default_factory=CommandConfig)
    rewards: str = "released"
    """Reward preset: ``released`` or ``paper``."""
    reward_scales: dict[str, float] = field(default_factory=dict)
    """Per-term overrides of the preset's scales (0 disables a term)."""
    reward_total_scale: float = 0.01
    """The released code divides the total by 100."""
    terminations: TerminationConfig = field(default_factory=TerminationConfig)
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)
    randomize_every: int = 50
    """Randomisation is resampled every ``randomize_every + U(0, 10)`` steps (and at reset)."""
    action_scale: float | tuple[float, float, float] = 0.45
    """Joint-target offset [rad] per unit action: one number for every joint, or (hip, thigh, calf) for
    every leg. 0.45 is the released A1 controller's ``hip_joint_angle``. At 0.45 a swing foot rises at most
    11 cm, below a 10-17 cm riser plus the foot's radius: the stairs recipe uses (0.45, 0.8, 0.8)
    (docs/blind.md#what-an-action-means)."""
    action_clip: float = 1.0
    action_delay: int = 2
    """Control steps between an action and its effect (released: 2)."""
    push_force: tuple[float, float] = (400.0, 900.0)
    """[N] applied for one control step to slow-commanded robots (0, 0 disables)."""
    push_every: int = 300
    lookahead: float = 0.15
    """Distance [m] ahead of the front feet for ``h_{t+dt}``."""
    lookahead_sweep: tuple[float, ...] = ()
    """Extra distances [m] for ``h_ahead_sweep`` (e.g. 0.05, 0.15, 0.25, 0.35 for Table I; each must be
    >= 0.05 because the second probe point lies 5 cm behind the first)."""
    terrain_dead_band: float = 0.08
    """Height differences below this [m] are zeroed in ``h_t`` / ``h_{t+dt}``."""
    velocity_filter: float = 0.1
    """Smoothing factor of the filtered base velocity in ``e_t``."""
    proprio_history: int = 0
    """Base observations kept in ``keys.PROPRIO_HISTORY`` (``[L, 42]``, oldest first; the adaptation module
    ``g_0`` reads 50); 0: not produced (it costs a copy of ``L x 42`` values per robot and step)."""
    camera: CameraConfig | None = None
    camera_rate: float = 15.0
    """Frames per second [Hz]."""
    contact_sensors: bool = True
    cuda_graph: bool = True
    """On a GPU, replay the per-step observation/reward pass as one CUDA graph (checked against eager at start)."""
    episode_id_offset: int = 0
    episode_id_stride: int = 1
    """Episode ids are ``offset + stride * k``: ``make_env`` gives worker ``r`` of ``W`` offset r, stride W,
    so ids stay unique across workers."""
    njmax: int = 96  # SimConfig.njmax: rows for nconmax contacts
    nconmax: int = 24
    imitation_kinds: tuple[str, ...] = ("rough", "stairs_up")
    """Terrain kinds whose samples carry the imitation mask (``priv/imitation_mask``). Released: fractal
    and up-stairs terrain; ``[flat]`` anchors the flat-ground gait to the reference instead (see
    ``algo.imitation.reference=flat_phase``)."""

    def __post_init__(self) -> None:
        # Nested groups may come as mappings (Hydra) or as preset names.
        presets = {("commands", "paper"): CommandConfig.paper, ("randomization", "rma"): RandomizationConfig.rma}
        for key, sub in _NESTED.items():
            value = getattr(self, key)
            if isinstance(value, str) and (key, value) in presets:
                setattr(self, key, presets[(key, value)]())
            elif value is not None and not isinstance(value, sub):
                setattr(self, key, dataclass_from(sub, value, sequences=tuple))
        _check(
            isinstance(self.num_envs, int) and self.num_envs >= 1,
            f"num_envs = {self.num_envs!r}; expected an integer >= 1",
        )
        _check(self.episode_length >= 2, f"episode_length = {self.episode_length}; expected >= 2")
        _check(self.rewards in ("released", "paper"), f"rewards = {self.rewards!r}; expected 'released' or 'paper'")
        self.action_scale = canonical_action_scale(self.action_scale)
        _check(self.action_clip > 0, f"action_clip = {self.action_clip}; expected > 0")
        _check(
            isinstance(self.action_delay, int) and 0 <= self.action_delay <= 10,
            f"action_delay = {self.action_delay!r}; expected an integer in [0, 10]",
        )
        _check(
            self.lookahead >= 0.05,
            f"lookahead = {self.lookahead}; expected >= 0.05 [m] (the point 5 cm behind must lie ahead)",
        )
        self.lookahead_sweep = tuple(float(v) for v in self.lookahead_sweep)
        short = [v for v in self.lookahead_sweep if not v >= 0.05]
        _check(
            not short,
            f"lookahead_sweep = {list(self.lookahead_sweep)}: {short} below 0.05 [m]; every distance must be "
            ">= 0.05 (the point 5 cm behind must lie ahead)",
        )
        _check(self.randomize_every >= 1, f"randomize_every = {self.randomize_every}; expected >= 1")
        _check(0 < self.velocity_filter <= 1, f"velocity_filter = {self.velocity_filter}; expected in (0, 1]")
        _check(
            isinstance(self.proprio_history, int)
            and not isinstance(self.proprio_history, bool)
            and 0 <= self.proprio_history <= 1000,
            f"proprio_history = {self.proprio_history!r}; expected an integer in [0, 1000] (0: no history)",
        )
        _check(self.camera_rate > 0, f"camera_rate = {self.camera_rate}; expected > 0 [Hz]")
        self.push_force = tuple(float(v) for v in self.push_force)
        self._check_flat_share()
        self.imitation_kinds = tuple(str(k) for k in self.imitation_kinds)
        _check(
            all(k in TERRAIN_KINDS for k in self.imitation_kinds),
            f"imitation_kinds = {list(self.imitation_kinds)}; expected terrain kinds out of {list(TERRAIN_KINDS)}",
        )

    def _check_flat_share(self) -> None:
        # Two places set the flat share; were they to disagree, one would be silently dropped
        # ("terrain.mix={flat:0.2,...}" training with 10% flat ground).
        cur, mix = self.curriculum, self.terrain.mix
        if not cur.enabled or cur.flat_fraction is None or "flat" not in mix:
            return
        share = flat_share(mix)
        _check(
            abs(share - cur.flat_fraction) < 1e-6,
            f"curriculum.flat_fraction = {cur.flat_fraction} but terrain.mix = {dict(mix)} gives flat ground "
            f"{share:.3g} of the worlds; expected them to agree (set the share in one place: drop "
            "curriculum.flat_fraction to use the mix's)",
        )

    def sim_config(self) -> SimConfig:
        return SimConfig(
            num_worlds=self.num_envs,
            device=self.device,
            robot=self.robot,
            physics_dt=self.physics_dt,
            substeps=self.substeps,
            terrain=self.terrain,
            camera=self.camera,
            contact_sensors=self.contact_sensors,
            njmax=self.njmax,
            nconmax=self.nconmax,
            seed=self.seed,
        )

    def actuation(self) -> dict[str, Any]:
        """What an action means: the settings a trained policy is tied to (saved with checkpoints and
        exported policies; see :func:`actuation_of`)."""
        return canonical_actuation({k: getattr(self, k) for k in ACTUATION_KEYS})

    def joint_action_scale(self, num_joints: int) -> list[float]:
        return joint_action_scale(self.action_scale, num_joints)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any] | "EnvConfig") -> "EnvConfig":
        return dataclass_from(cls, values, sequences=tuple)


def joint_action_scale(action_scale: Any, num_joints: int) -> list[float]:
    """``action_scale`` per joint [rad]: one number everywhere, or a (hip, thigh, calf) triple repeated over the legs."""
    scale = canonical_action_scale(action_scale)
    if isinstance(scale, float):
        return [scale] * num_joints
    _check(
        num_joints % 3 == 0,
        f"action_scale = {list(scale)} gives (hip, thigh, calf) per leg, "
        f"but the robot has {num_joints} joints; expected a multiple of 3 (or one number)",
    )
    return list(scale) * (num_joints // 3)


def actuation_of(env_node: Mapping[str, Any] | EnvConfig | None) -> dict[str, Any]:
    """``{action_scale, action_clip, action_delay}`` of an env config node (defaults where absent)."""
    if isinstance(env_node, EnvConfig):
        return env_node.actuation()
    node, defaults = to_container(env_node) or {}, EnvConfig()
    return canonical_actuation({k: node.get(k, getattr(defaults, k)) for k in ACTUATION_KEYS})


def commands_of(env_node: Mapping[str, Any] | EnvConfig | None) -> dict[str, Any]:
    """The velocity-command rule (``CommandConfig``) of an env config node as a plain dict, ranges as
    lists: what a checkpoint records so that an evaluation can tell when it asks for another task."""
    if isinstance(env_node, EnvConfig):
        commands = env_node.commands
    else:  # only the commands node: the trainer also runs envs of other kinds, with other fields
        node = to_container(env_node) or {}
        commands = EnvConfig(commands=node.get("commands") or CommandConfig()).commands
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(commands).items()}
