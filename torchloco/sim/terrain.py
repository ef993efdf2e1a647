"""Terrain as pure geometry: per-world parameters -> static boxes / heightfield placement -> heights.

Every world holds the same shapes: ``num_boxes(cfg)`` boxes and, when rough terrain is in the mix,
one heightfield. A world's kind decides where they sit; unused shapes are parked far below the
ground plane (static shapes never collide with each other). Stairs are nested boxes (step ``i``
spans from its riser to the far landing), inclines a pitched slab plus a landing, chamfers a
45-degree square bar laid along the edge. The same arrays drive the collision geometry and the
height query, so the two agree by construction.

All functions are pure: tensors in, tensors out, no Newton. Units: metres, radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from torchloco.sim.config import TERRAIN_KINDS, TerrainConfig

KIND_INDEX = {k: i for i, k in enumerate(TERRAIN_KINDS)}
PARK_Z = -20.0  # [m] where unused shapes wait
LANDING = 3.0  # [m] flat landing beyond the last step / ramp
BACK = 3.0  # [m] platform behind the start for stairs down / incline down
SLAB_THICKNESS = 0.4  # [m]
HFIELD_CENTER_X = 4.5  # [m] so that a robot starting at x = 0 has ~10 m of rough ground ahead


@dataclass
class TerrainParams:
    """Per-world terrain parameters (CPU tensors, leading dim = worlds)."""

    kind: torch.Tensor  # [N] int64, index into TERRAIN_KINDS
    step_height: torch.Tensor  # [N] [m]
    step_length: torch.Tensor  # [N] [m]
    chamfered: torch.Tensor  # [N] bool
    incline: torch.Tensor  # [N] [rad]
    rough_offset: torch.Tensor  # [N, 2] [m] heightfield centre in the world frame

    def __len__(self) -> int:
        return self.kind.shape[0]

    def select(self, idx: torch.Tensor) -> "TerrainParams":
        return TerrainParams(*(getattr(self, f)[idx] for f in self.__dataclass_fields__))

    def assign(self, idx: torch.Tensor, other: "TerrainParams") -> None:
        for f in self.__dataclass_fields__:
            getattr(self, f)[idx] = getattr(other, f)

    def kind_names(self) -> list[str]:
        return [TERRAIN_KINDS[int(k)] for k in self.kind]


def num_boxes(cfg: TerrainConfig) -> int:
    """Boxes per world for this configuration (0 when only flat / rough terrain is used)."""
    if not cfg.needs_boxes:
        return 0
    per_step = 3 if cfg.chamfer > 0 else 1
    return max(cfg.num_steps * per_step, 2)


def sample_terrain(
    cfg: TerrainConfig,
    num_worlds: int,
    generator: torch.Generator,
    kinds: list[str] | None = None,
    height_range: tuple[float, float] | None = None,
) -> TerrainParams:
    """Draw terrain for ``num_worlds`` worlds.

    ``kinds`` fixes each world's kind (else the mix is split in proportion, deterministically);
    ``height_range`` overrides ``cfg.step_height`` (a curriculum level): two floats, or two ``[num_worlds]``
    tensors for a range per world.
    """
    if kinds is None:
        kinds = split_mix(cfg.mix, num_worlds)
    if len(kinds) != num_worlds:
        raise ValueError(f"got {len(kinds)} terrain kinds for {num_worlds} worlds")
    for k in kinds:
        if k not in KIND_INDEX:
            raise ValueError(f"unknown terrain kind {k!r}; expected one of {TERRAIN_KINDS}")
    kind = torch.tensor([KIND_INDEX[k] for k in kinds], dtype=torch.long)
    lo, hi = height_range if height_range is not None else cfg.step_height
    lo, hi = torch.as_tensor(lo, dtype=torch.float32), torch.as_tensor(hi, dtype=torch.float32)
    if not bool(((0 < lo) & (lo <= hi)).all()):
        raise ValueError(f"step height range {(lo.tolist(), hi.tolist())}; expected 0 < low <= high [m]")
    u = torch.rand(num_worlds, generator=generator)
    step_height = lo + (hi - lo) * u
    down = kind == KIND_INDEX["stairs_down"]
    step_height = torch.where(down, step_height.clamp(max=cfg.down_height_max), step_height)
    lengths = torch.tensor(cfg.step_lengths)
    step_length = lengths[torch.randint(len(lengths), (num_worlds,), generator=generator)]
    chamfered = (torch.rand(num_worlds, generator=generator) < cfg.chamfer_fraction) & (cfg.chamfer > 0)
    a0, a1 = cfg.incline_angle
    incline = a0 + (a1 - a0) * torch.rand(num_worlds, generator=generator)
    offset = torch.stack(
        [
            HFIELD_CENTER_X + 2 * torch.rand(num_worlds, generator=generator) - 1,
            2 * torch.rand(num_worlds, generator=generator) - 1,
        ],
        dim=-1,
    )
    return TerrainParams(kind, step_height, step_length, chamfered, incline, offset)


def split_mix(mix: dict[str, float], num_worlds: int) -> list[str]:
    """Split worlds between kinds in proportion to the weights (largest remainder), in a fixed order."""
    names = [k for k, w in mix.items() if w > 0]
    weights = np.array([mix[k] for k in names], dtype=np.float64)
    exact = weights / weights.sum() * num_worlds
    counts = np.floor(exact).astype(int)
    for i in np.argsort(-(exact - counts))[: num_worlds - counts.sum()]:
        counts[i] += 1
    return [k for k, c in zip(names, counts) for _ in range(c)]


@dataclass
class BoxLayout:
    center: torch.Tensor  # [N, K, 3]
    half: torch.Tensor  # [N, K, 3]
    pitch: torch.Tensor  # [N, K] rotation about +y [rad]


def box_layout(params: TerrainParams, cfg: TerrainConfig) -> BoxLayout:
    """Place every world's boxes for its terrain kind."""
    n, k = len(params), num_boxes(cfg)
    center = torch.zeros(n, k, 3)
    half = torch.full((n, k, 3), 0.05)
    pitch = torch.zeros(n, k)
    center[..., 2] = PARK_Z
    if k == 0:
        return BoxLayout(center, half, pitch)
    w = cfg.lane_half_width
    steps = cfg.num_steps
    for i_world in range(n):
        kind = TERRAIN_KINDS[int(params.kind[i_world])]
        boxes: list[tuple[float, float, float, float, float]] = []  # (x0, x1, z0, z1, pitch) or diamond
        h = float(params.step_height[i_world])
        length = float(params.step_length[i_world])
        c = cfg.chamfer if bool(params.chamfered[i_world]) else 0.0
        if kind in ("stairs_up", "stairs_down"):
            x_far = cfg.first_step + steps * length + LANDING
            for i in range(steps):
                riser = cfg.first_step + i * length
                if kind == "stairs_up":
                    top, lo_x, hi_x, edge, inward = (i + 1) * h, riser, x_far, riser, 1.0
                else:
                    top, lo_x, hi_x, edge, inward = (steps - i) * h, -BACK, riser, riser, -1.0
                if cfg.chamfer > 0:
                    cc = c if c > 0 else 1e-3  # unchamfered worlds keep the shapes, chamfer ~0
                    if inward > 0:
                        boxes.append(("box", lo_x, hi_x, 0.0, top - cc))
                        boxes.append(("box", lo_x + cc, hi_x, 0.0, top))
                    else:
                        boxes.append(("box", lo_x, hi_x, 0.0, top - cc))
                        boxes.append(("box", lo_x, hi_x - cc, 0.0, top))
                    boxes.append(("diamond", edge + inward * cc, top - cc, cc))
                else:
                    boxes.append(("box", lo_x, hi_x, 0.0, top))
        elif kind in ("incline_up", "incline_down"):
            theta = float(params.incline[i_world])
            x0, lr = cfg.first_step, cfg.incline_length
            rise = lr * math.tan(theta)
            if kind == "incline_up":
                boxes.append(("slab", x0, 0.0, x0 + lr, rise))
                boxes.append(("box", x0 + lr, x0 + lr + LANDING, 0.0, rise))
            else:
                boxes.append(("box", -BACK, x0, 0.0, rise))
                boxes.append(("slab", x0, rise, x0 + lr, 0.0))
        for j, b in enumerate(boxes):
            if b[0] == "box":
                _, x0_, x1_, z0_, z1_ = b
                center[i_world, j] = torch.tensor([(x0_ + x1_) / 2, 0.0, (z0_ + z1_) / 2])
                half[i_world, j] = torch.tensor([(x1_ - x0_) / 2, w, max((z1_ - z0_) / 2, 1e-4)])
            elif b[0] == "diamond":
                _, cx, cz, cc = b
                center[i_world, j] = torch.tensor([cx, 0.0, cz])
                s = cc / math.sqrt(2.0)
                half[i_world, j] = torch.tensor([s, w, s])
                pitch[i_world, j] = math.pi / 4
            else:  # slab: top face from (xa, za) to (xb, zb), buried at the low end
                _, xa, za, xb, zb = b
                ang = math.atan2(zb - za, xb - xa)
                d = torch.tensor([math.cos(ang), math.sin(ang)])
                nrm = torch.tensor([-math.sin(ang), math.cos(ang)])
                a, bb = torch.tensor([xa, za]), torch.tensor([xb, zb])
                bury = 0.5
                if za < zb:
                    a = a - bury * d
                else:
                    bb = bb + bury * d
                mid = (a + bb) / 2 - nrm * SLAB_THICKNESS / 2
                center[i_world, j] = torch.tensor([mid[0], 0.0, mid[1]])
                half[i_world, j] = torch.tensor([float((bb - a).norm()) / 2, w, SLAB_THICKNESS / 2])
                pitch[i_world, j] = -ang  # rotation about +y maps local +x to (cos, -sin) in (x, z)
    return BoxLayout(center, half, pitch)


# ---------------------------------------------------------------------------------------------
# Heightfield
# ---------------------------------------------------------------------------------------------


def fractal_heightfield(cfg: TerrainConfig, seed: int = 0) -> np.ndarray:
    """Smooth fractal ground, ``[samples, samples]`` heights in ``[0, z_scale]`` [m].

    Value noise: random grids at doubling resolution, bicubically upsampled and summed with
    halving amplitude (``rough_octaves`` octaves), then scaled to ``rough_z_scale``.
    """
    rng = np.random.default_rng(seed)
    n = cfg.rough_samples
    total = np.zeros((n, n))
    for octave in range(cfg.rough_octaves):
        cells = 12 * 2**octave  # ~1 m features at the first octave on a 12 m field
        coarse = torch.tensor(rng.standard_normal((1, 1, cells, cells)), dtype=torch.float64)
        fine = torch.nn.functional.interpolate(coarse, size=(n, n), mode="bicubic", align_corners=True)
        total += fine[0, 0].numpy() * 0.5**octave
    total -= total.min()
    peak = total.max()
    if peak > 0:
        total *= cfg.rough_z_scale / peak
    return total.astype(np.float32)


# ---------------------------------------------------------------------------------------------
# Height query
# ---------------------------------------------------------------------------------------------


class HeightMap:
    """Terrain height at arbitrary points of chosen worlds, from the same arrays as the collision shapes."""

    def __init__(self, cfg: TerrainConfig, hfield: np.ndarray | None, device: torch.device | str = "cpu"):
        self.cfg = cfg
        self.device = torch.device(device)
        self.hfield = None if hfield is None else torch.as_tensor(hfield, device=self.device)
        self.half_size = cfg.rough_size / 2
        self.corners: torch.Tensor | None = None  # [N, K, 4, 2] (x, z) of each box's cross-section
        self.y_half: torch.Tensor | None = None  # [N, K] half-width across the lane, 0 for parked boxes
        self.y_center: torch.Tensor | None = None
        self.hfield_origin: torch.Tensor | None = None  # [N, 3] (x, y, z) of the heightfield centre

    def set_layout(self, layout: BoxLayout, hfield_origin: torch.Tensor | None) -> None:
        c, h, p = (t.to(self.device) for t in (layout.center, layout.half, layout.pitch))
        cos, sin = torch.cos(p), torch.sin(p)
        # local (x, z) corner offsets -> world (x, z): x' = cos*x + sin*z, z' = -sin*x + cos*z
        signs = torch.tensor([[1, 1], [-1, 1], [-1, -1], [1, -1]], device=self.device, dtype=c.dtype)
        lx = signs[:, 0] * h[..., None, 0]
        lz = signs[:, 1] * h[..., None, 2]
        wx = c[..., None, 0] + cos[..., None] * lx + sin[..., None] * lz
        wz = c[..., None, 2] - sin[..., None] * lx + cos[..., None] * lz
        self.corners = torch.stack([wx, wz], dim=-1)
        self.y_half = h[..., 1]
        self.y_center = c[..., 1]
        self.hfield_origin = None if hfield_origin is None else hfield_origin.to(self.device)

    def update_worlds(self, world_ids: torch.Tensor, layout: BoxLayout, hfield_origin: torch.Tensor | None) -> None:
        """Refresh the cached geometry of some worlds (``layout`` holds only those worlds)."""
        sub = HeightMap(self.cfg, None, self.device)
        sub.set_layout(layout, hfield_origin)
        ids = world_ids.to(self.device)
        if self.corners is not None and self.corners.shape[1] > 0:
            self.corners[ids] = sub.corners
            self.y_half[ids] = sub.y_half
            self.y_center[ids] = sub.y_center
        if hfield_origin is not None and self.hfield_origin is not None:
            self.hfield_origin[ids] = sub.hfield_origin

    def height(self, world_ids: torch.Tensor, xy: torch.Tensor) -> torch.Tensor:
        """Terrain height [m] at ``xy`` (``[..., 2]``, world frame) of worlds ``world_ids`` (broadcast to ``xy[..., 0]``)."""
        xy = xy.to(self.device)
        shape = xy.shape[:-1]
        ids = torch.as_tensor(world_ids, device=self.device).expand(shape).reshape(-1)
        pts = xy.reshape(-1, 2)
        z = torch.zeros(pts.shape[0], device=self.device, dtype=pts.dtype)
        if self.corners is not None and self.corners.shape[1] > 0:
            z = torch.maximum(z, self._box_height(ids, pts))
        if self.hfield is not None and self.hfield_origin is not None:
            z = torch.maximum(z, self._hfield_height(ids, pts))
        return z.reshape(shape)

    def _box_height(self, ids: torch.Tensor, pts: torch.Tensor) -> torch.Tensor:
        corners = self.corners[ids]  # [M, K, 4, 2]
        a = corners
        b = torch.roll(corners, shifts=-1, dims=2)
        x = pts[:, None, None, 0]
        xa, za, xb, zb = a[..., 0], a[..., 1], b[..., 0], b[..., 1]
        lo, hi = torch.minimum(xa, xb), torch.maximum(xa, xb)
        inside_x = (x >= lo - 1e-6) & (x <= hi + 1e-6)
        denom = torch.where((xb - xa).abs() < 1e-9, torch.ones_like(xb), xb - xa)
        t = ((x - xa) / denom).clamp(0, 1)
        zedge = torch.where((xb - xa).abs() < 1e-9, torch.maximum(za, zb), za + t * (zb - za))
        zedge = torch.where(inside_x, zedge, torch.full_like(zedge, -1e9))
        ztop = zedge.amax(dim=-1)  # [M, K]
        inside_y = (pts[:, None, 1] - self.y_center[ids]).abs() <= self.y_half[ids]
        ztop = torch.where(inside_y, ztop, torch.full_like(ztop, -1e9))
        return ztop.amax(dim=-1)

    def _hfield_height(self, ids: torch.Tensor, pts: torch.Tensor) -> torch.Tensor:
        origin = self.hfield_origin[ids]
        rows, cols = self.hfield.shape
        local = pts - origin[:, :2]
        hs = self.half_size
        # An exploded world's NaN position would index far outside the grid (a device-side assert on a GPU,
        # inside the graphed observation pass): it reads the centre instead, and its height is discarded.
        finite = torch.isfinite(local).all(dim=-1)
        local = torch.where(finite[:, None], local, torch.zeros_like(local))
        inside = (local.abs() <= hs).all(dim=-1) & finite
        # MuJoCo: columns run along x, rows along y, both from -half to +half. The cell's first index stops
        # at the last cell (cols - 2): a point on or past the far edge would otherwise index one past the
        # grid (cols - 1 - 1e-6 rounds to cols - 1 in float32).
        fc = ((local[:, 0] + hs) / (2 * hs) * (cols - 1)).clamp(0, cols - 1)
        fr = ((local[:, 1] + hs) / (2 * hs) * (rows - 1)).clamp(0, rows - 1)
        c0, r0 = fc.floor().long().clamp(max=cols - 2), fr.floor().long().clamp(max=rows - 2)
        tx, ty = fc - c0, fr - r0
        hf = self.hfield.to(pts.dtype)
        h00, h01 = hf[r0, c0], hf[r0, c0 + 1]
        h10, h11 = hf[r0 + 1, c0], hf[r0 + 1, c0 + 1]
        # MuJoCo splits each cell into two triangles along the (r0, c0)-(r0+1, c0+1) diagonal.
        lower = tx >= ty
        z_lower = h00 + tx * (h01 - h00) + ty * (h11 - h01)
        z_upper = h00 + ty * (h10 - h00) + tx * (h11 - h10)
        z = torch.where(lower, z_lower, z_upper) + origin[:, 2]
        return torch.where(inside, z, torch.full_like(z, -1e9))
