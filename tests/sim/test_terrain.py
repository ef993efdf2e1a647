"""Terrain geometry: the height query agrees with the collision shapes (a dropped sphere rests on it)."""

import numpy as np
import pytest
import torch
import warp as wp

from torchloco.sim.config import TerrainConfig
from torchloco.sim.terrain import HeightMap, box_layout, fractal_heightfield, num_boxes, sample_terrain, split_mix

RADIUS = 0.02  # [m]


def _heightmap(cfg, params, hfield=None, origin=None):
    hm = HeightMap(cfg, hfield)
    hm.set_layout(box_layout(params, cfg), origin)
    return hm


def _params(cfg, kinds, height=0.15, length=0.4, incline=0.2):
    p = sample_terrain(cfg, len(kinds), torch.Generator().manual_seed(0), kinds=kinds)
    p.step_height[:], p.step_length[:], p.incline[:] = height, length, incline
    p.chamfered[:] = False
    return p


def test_stair_heights_step_up_and_down_at_the_risers():
    cfg = TerrainConfig(mix={"stairs_up": 1, "stairs_down": 1}, num_steps=4, first_step=1.0)
    hm = _heightmap(cfg, _params(cfg, ["stairs_up", "stairs_down"]))
    xs = torch.tensor([0.0, 0.99, 1.01, 1.41, 1.81, 3.0])
    up = hm.height(torch.zeros(6, dtype=torch.long), torch.stack([xs, torch.zeros(6)], -1))
    down = hm.height(torch.ones(6, dtype=torch.long), torch.stack([xs, torch.zeros(6)], -1))
    assert torch.allclose(up, torch.tensor([0.0, 0.0, 0.15, 0.30, 0.45, 0.60]), atol=1e-5)
    assert torch.allclose(down, torch.tensor([0.60, 0.60, 0.45, 0.30, 0.15, 0.0]), atol=1e-5)


def test_chamfer_cuts_the_edge_at_45_degrees():
    cfg = TerrainConfig(mix={"stairs_up": 1}, num_steps=2, first_step=1.0, chamfer=0.025, chamfer_fraction=1.0)
    p = _params(cfg, ["stairs_up"])
    p.chamfered[:] = True
    hm = _heightmap(cfg, p)
    assert num_boxes(cfg) == 6
    xs = torch.tensor([1.0 + 0.005, 1.0 + 0.0125, 1.0 + 0.03])
    h = hm.height(torch.zeros(3, dtype=torch.long), torch.stack([xs, torch.zeros(3)], -1))
    assert torch.allclose(h, torch.tensor([0.15 - 0.02, 0.15 - 0.0125, 0.15]), atol=1e-4)


def test_split_mix_is_proportional():
    kinds = split_mix({"flat": 0.1, "stairs_up": 0.9}, 20)
    assert kinds.count("flat") == 2 and kinds.count("stairs_up") == 18


def _sphere_scene(cfg, params, xy, hfield, origin):
    import newton

    from torchloco.sim.scene import RIGID_GAP, box_xform

    layout = box_layout(params, cfg)
    scene = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(scene)
    scene.rigid_gap = RIGID_GAP
    hf = newton.Heightfield(
        data=hfield,
        nrow=hfield.shape[0],
        ncol=hfield.shape[1],
        hx=cfg.rough_size / 2,
        hy=cfg.rough_size / 2,
        min_z=0.0,
        max_z=float(hfield.max()),
    )
    hm = _heightmap(cfg, params, hfield, origin)
    start_z = hm.height(torch.arange(len(params)), xy) + 0.1
    for w in range(len(params)):
        scene.begin_world()
        body = scene.add_body(
            xform=wp.transform((float(xy[w, 0]), float(xy[w, 1]), float(start_z[w])), wp.quat_identity())
        )
        scene.add_shape_sphere(body, radius=RADIUS, cfg=newton.ModelBuilder.ShapeConfig(mu=1.0, density=1000.0))
        for j in range(layout.center.shape[1]):
            scene.add_shape_box(
                -1,
                xform=box_xform(layout.center[w, j], float(layout.pitch[w, j])),
                hx=float(layout.half[w, j, 0]),
                hy=float(layout.half[w, j, 1]),
                hz=float(layout.half[w, j, 2]),
            )
        o = origin[w]
        scene.add_shape_heightfield(
            xform=wp.transform(tuple(float(v) for v in o), wp.quat_identity()),
            heightfield=hf,
            custom_attributes={"mujoco:hfield_base": 0.5},
        )
        scene.end_world()
    scene.add_ground_plane()
    return scene.finalize(), hm


def test_height_query_agrees_with_where_a_dropped_sphere_rests():
    import newton

    cfg = TerrainConfig(
        mix={"stairs_up": 1, "stairs_down": 1, "incline_up": 1, "rough": 1},
        num_steps=4,
        first_step=1.0,
        rough_samples=60,
    )
    kinds = ["stairs_up", "stairs_down", "incline_up", "rough"]
    params = _params(cfg, kinds, incline=0.2)
    hfield = fractal_heightfield(cfg, seed=3)
    origin = torch.tensor([[0.0, 0.0, -20.0]] * 3 + [[0.0, 0.0, 0.0]])
    xy = torch.tensor([[1.6, 0.3], [0.5, -0.2], [2.0, 0.1], [0.7, 1.3]])
    model, hm = _sphere_scene(cfg, params, xy, hfield, origin)
    solver = newton.solvers.SolverMuJoCo(model, njmax=40, nconmax=16)
    state, control = model.state(), model.control()
    newton.eval_fk(model, state.joint_q, state.joint_qd, state)
    for _ in range(int(0.4 / 0.005)):
        solver.step(state, state, control, None, 0.005)
    q = wp.to_torch(state.joint_q).view(4, 7)
    centre = q[:, :3]
    ground = hm.height(torch.arange(4), centre[:, :2])
    # A sphere touches a plane of slope theta with its centre r / cos(theta) above the surface.
    slope = torch.tensor([0.0, 0.0, 0.2, 0.0])
    expected = ground + RADIUS / torch.cos(slope)
    assert torch.allclose(centre[:, 2], expected, atol=0.004), (centre[:, 2], expected)
    assert float(ground[0]) == pytest.approx(0.30, abs=1e-5)  # second tread
    assert float(ground[3]) > 0.0  # on the fractal field, not the ground plane


def test_fractal_heightfield_range():
    cfg = TerrainConfig(mix={"rough": 1}, rough_samples=40, rough_z_scale=0.22)
    h = fractal_heightfield(cfg, seed=0)
    assert h.shape == (40, 40)
    assert h.min() == pytest.approx(0.0) and h.max() == pytest.approx(0.22, rel=1e-5)
    assert not np.allclose(h, fractal_heightfield(cfg, seed=1))


def test_height_query_of_a_non_finite_point_is_the_boxes_and_never_indexes_off_the_grid():
    """An exploded world's position is NaN or inf: the heightfield lookup must not turn it into an index
    (on a GPU that is a device-side assert inside the graphed observation pass, which ended a run)."""
    cfg = TerrainConfig(mix={"rough": 1}, rough_samples=40)
    params = _params(cfg, ["rough"] * 4)
    hfield = fractal_heightfield(cfg, seed=1)
    hm = _heightmap(cfg, params, hfield, torch.zeros(4, 3))
    nan, inf = float("nan"), float("inf")
    pts = torch.tensor([[nan, 0.0], [0.0, inf], [-inf, nan], [0.1, 0.2]])
    z = hm.height(torch.arange(4), pts)
    assert torch.isfinite(z).all()
    assert torch.equal(z[:3], torch.zeros(3))  # off the field: the ground plane's height
    assert float(z[3]) == pytest.approx(float(hm.height(torch.tensor([3]), pts[3:])[0]))


def test_height_query_on_and_past_the_far_edges_of_the_heightfield_stays_on_the_grid():
    """A robot that walks off the fractal field's +x or +y edge (or looks past it) is clamped to the edge: the
    first index of its cell must stop at the last cell, not one past the grid (an index-out-of-bounds
    device-side assert on a GPU, an IndexError on the CPU)."""
    cfg = TerrainConfig(mix={"rough": 1}, rough_samples=40, rough_size=12.0)
    hfield = fractal_heightfield(cfg, seed=2)
    hm = _heightmap(cfg, _params(cfg, ["rough"]), hfield, torch.zeros(1, 3))
    edge = cfg.rough_size / 2
    pts = torch.tensor(
        [[edge, 0.0], [0.0, edge], [edge, edge], [edge + 0.5, 0.0], [0.0, edge + 3.0], [edge - 1e-7, -edge]]
    )
    z = hm.height(torch.zeros(len(pts), dtype=torch.long), pts)
    rows, cols = hfield.shape
    centre_row, centre_col = (rows - 1) / 2, (cols - 1) / 2
    assert float(z[0]) == pytest.approx(float(np.interp(centre_row, range(rows), hfield[:, -1])), abs=1e-5)
    assert float(z[1]) == pytest.approx(float(np.interp(centre_col, range(cols), hfield[-1, :])), abs=1e-5)
    assert float(z[2]) == pytest.approx(float(hfield[-1, -1]), abs=1e-5)
    assert torch.equal(z[3:5], torch.zeros(2))  # past the edge: the ground plane
    assert float(z[5]) == pytest.approx(float(hfield[0, -1]), abs=1e-4)
