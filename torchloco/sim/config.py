"""Configuration of the simulation layer: plain dataclasses, validated on construction.

Every bad value raises ``ValueError`` naming the field, the value and what was expected, so a
typo in a Hydra override fails at start-up rather than as NaNs an hour into training.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

from torchloco.configutil import dataclass_from

TERRAIN_KINDS = ("flat", "stairs_up", "stairs_down", "incline_up", "incline_down", "rough")


def _check(cond: bool, msg: str) -> None:
    if not cond:
        raise ValueError(msg)


@dataclass
class TerrainConfig:
    """Terrain per world. Every world holds the same set of static shapes (a Newton/MuJoCo Warp rule);
    a world's kind decides where they sit, so a curriculum can change kinds without rebuilding."""

    mix: dict[str, float] = field(default_factory=lambda: {"flat": 1.0})
    """Kind -> weight; worlds are split between kinds in proportion."""
    step_height: tuple[float, float] = (0.10, 0.23)
    """Stair riser height range [m] (uniform per world)."""
    step_lengths: tuple[float, ...] = (0.30, 0.40, 0.50, 0.60)
    """Tread lengths [m], one drawn per world."""
    down_height_max: float = 0.17
    """Riser cap for stairs down [m] (released code)."""
    num_steps: int = 8
    """Steps per staircase."""
    first_step: float = 0.8
    """Distance from the robot's start to the first riser [m]."""
    chamfer: float = 0.0
    """Edge chamfer [m] (0 disables; the released code chamfers by 0.025)."""
    chamfer_fraction: float = 0.5
    """Fraction of stair worlds whose edges are chamfered when ``chamfer > 0``."""
    incline_angle: tuple[float, float] = (0.05, 0.25)
    """Incline slope range [rad]."""
    incline_length: float = 3.0
    """Length of the inclined ramp along x [m]."""
    lane_half_width: float = 2.0
    """Half-width of stairs and ramps across the lane [m]."""
    rough_size: float = 12.0
    """Side of the fractal heightfield [m]."""
    rough_samples: int = 200
    """Samples per side of the fractal heightfield."""
    rough_octaves: int = 2
    rough_z_scale: float = 0.22
    """Peak-to-peak height of the fractal terrain [m]."""
    friction: float = 0.1
    """Friction of the terrain shapes; MuJoCo takes the larger of two frictions, so keeping the terrain
    low lets the randomised foot friction decide."""

    def __post_init__(self) -> None:
        mix = dict(self.mix)
        _check(len(mix) > 0, "terrain.mix is empty; expected at least one of " + ", ".join(TERRAIN_KINDS))
        for kind, weight in mix.items():
            _check(
                kind in TERRAIN_KINDS, f"unknown terrain kind {kind!r} in terrain.mix; expected one of {TERRAIN_KINDS}"
            )
            _check(float(weight) >= 0, f"terrain.mix[{kind!r}] = {weight}; expected a weight >= 0")
        _check(sum(float(w) for w in mix.values()) > 0, f"terrain.mix weights sum to 0: {mix}")
        self.mix = {k: float(v) for k, v in mix.items()}
        lo, hi = (float(v) for v in self.step_height)
        _check(0 < lo <= hi <= 0.5, f"terrain.step_height = {self.step_height}; expected 0 < low <= high <= 0.5 [m]")
        self.step_height = (lo, hi)
        self.step_lengths = tuple(float(v) for v in self.step_lengths)
        _check(
            len(self.step_lengths) > 0 and all(v >= 0.15 for v in self.step_lengths),
            f"terrain.step_lengths = {self.step_lengths}; expected tread lengths >= 0.15 [m]",
        )
        _check(self.num_steps >= 1, f"terrain.num_steps = {self.num_steps}; expected >= 1")
        _check(self.down_height_max > 0, f"terrain.down_height_max = {self.down_height_max}; expected > 0 [m]")
        _check(
            0 <= self.chamfer < min(self.step_lengths) / 2 and self.chamfer < lo,
            f"terrain.chamfer = {self.chamfer}; expected 0 <= chamfer < min(step height, tread / 2)",
        )
        a0, a1 = (float(v) for v in self.incline_angle)
        _check(
            0 <= a0 <= a1 < 0.6, f"terrain.incline_angle = {self.incline_angle}; expected 0 <= low <= high < 0.6 [rad]"
        )
        self.incline_angle = (a0, a1)
        _check(self.first_step > 0.3, f"terrain.first_step = {self.first_step}; expected > 0.3 [m] (room to stand)")
        _check(
            self.rough_samples >= 8 and self.rough_size > 1, "terrain.rough_samples >= 8 and rough_size > 1 expected"
        )
        _check(self.rough_z_scale >= 0, f"terrain.rough_z_scale = {self.rough_z_scale}; expected >= 0 [m]")
        _check(self.friction >= 0, f"terrain.friction = {self.friction}; expected >= 0")

    @property
    def needs_boxes(self) -> bool:
        return any(k in self.mix for k in ("stairs_up", "stairs_down", "incline_up", "incline_down"))

    @property
    def needs_heightfield(self) -> bool:
        return "rough" in self.mix


@dataclass
class CameraConfig:
    """Egocentric camera on the trunk (the authors' RealSense D435 looks forward and down)."""

    width: int = 64
    height: int = 48
    fov_y: float = 58.0
    """Vertical field of view [deg] (D435 colour: about 42, depth: 58)."""
    mount_pos: tuple[float, float, float] = (0.27, 0.0, 0.05)
    """Camera position in the trunk frame [m]."""
    pitch: float = 0.5
    """Downward tilt [rad]."""
    yaw: float = 0.0
    """Yaw offset [rad]; the prism test rotates it (about 0.52 for 30 deg)."""
    max_depth: float = 4.0
    """Depth beyond which pixels read as ``max_depth`` [m]."""

    def __post_init__(self) -> None:
        _check(self.width >= 4 and self.height >= 4, f"camera size {self.width}x{self.height}; expected at least 4x4")
        _check(1.0 < self.fov_y < 170.0, f"camera.fov_y = {self.fov_y}; expected degrees in (1, 170)")
        _check(self.max_depth > 0, f"camera.max_depth = {self.max_depth}; expected > 0 [m]")
        self.mount_pos = tuple(float(v) for v in self.mount_pos)


@dataclass
class SimConfig:
    """One Newton model holding ``num_worlds`` robots, each in its own world."""

    num_worlds: int = 64
    device: str = "cpu"
    """``"cpu"`` (default, GPU-free) or ``"cuda"`` / ``"cuda:K"``."""
    robot: Any = "a1"
    """A registered robot name, a mapping of :class:`RobotSpec` fields, or a spec."""
    physics_dt: float = 0.005
    """Physics step [s]."""
    substeps: int = 2
    """Physics steps per control step (0.005 x 2 = 100 Hz; the paper's 0.0025 x 4 also gives 100 Hz)."""
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    camera: CameraConfig | None = None
    contact_sensors: bool = True
    """Foot contact forces and non-foot contact flags (Newton ``SensorContact``, about +6% cost)."""
    njmax: int = 96
    """Constraint rows per world (contacts and limits): four per contact (pyramidal friction cone), so
    96 holds ``nconmax`` = 24 contacts. At 64, robots coming down 19-23 cm steps had rows dropped in
    0.06-0.10% of substeps (14-24% of the robots within 4 s; ``tools/contact_capacity.py``)."""
    nconmax: int = 24
    """Contacts per world."""
    solver_iterations: int | None = None
    """MuJoCo solver iterations (None: MuJoCo's default)."""
    max_speed: float = 20.0
    """A world whose trunk or joints move faster than this [m/s, and x5 rad/s for joints] counts as exploded."""
    seed: int = 0
    use_cuda_graph: bool = True
    """Capture the substeps as a CUDA graph on CUDA devices."""
    cpu_graph: bool = True
    """Also capture (replay without Python launch overhead) on the CPU."""

    def __post_init__(self) -> None:
        _check(
            isinstance(self.num_worlds, int) and self.num_worlds >= 1,
            f"num_worlds = {self.num_worlds!r}; expected an integer >= 1",
        )
        _check(
            self.physics_dt > 0 and self.physics_dt <= 0.02,
            f"physics_dt = {self.physics_dt}; expected in (0, 0.02] [s]",
        )
        _check(
            isinstance(self.substeps, int) and self.substeps >= 1,
            f"substeps = {self.substeps!r}; expected an integer >= 1",
        )
        dev = str(self.device)
        ok = dev == "cpu" or dev == "cuda" or (dev.startswith("cuda:") and dev[5:].isdigit())
        _check(ok, f"device = {self.device!r}; expected 'cpu', 'cuda' or 'cuda:K'")
        if isinstance(self.terrain, Mapping):
            self.terrain = dataclass_from(TerrainConfig, self.terrain, sequences=tuple)
        if isinstance(self.camera, Mapping):
            self.camera = dataclass_from(CameraConfig, self.camera, sequences=tuple)
        _check(
            self.njmax >= 8 and self.nconmax >= 4,
            f"njmax = {self.njmax}, nconmax = {self.nconmax}; expected >= 8 and >= 4",
        )

    @property
    def control_dt(self) -> float:
        return self.physics_dt * self.substeps
