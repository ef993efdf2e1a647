"""The scene builder: N replicated worlds give the model that building them world by world gives."""

import numpy as np
import pytest
import torch
import warp as wp

import newton
from torchloco.robots import get_robot
from torchloco.sim.config import SimConfig, TerrainConfig
from torchloco.sim.scene import RIGID_GAP, box_xform, build_robot, build_scene, place_terrain_shapes
from torchloco.sim.terrain import box_layout, fractal_heightfield, num_boxes, sample_terrain


def _world_by_world(cfg, spec, params, layout, hfield, origin):
    """The world-by-world builder that replication replaced: each world's robot, boxes and heightfield added in turn."""
    robot_builder, _ = build_robot(spec)
    scene = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(scene)
    scene.rigid_gap = RIGID_GAP
    terrain_cfg = newton.ModelBuilder.ShapeConfig(mu=cfg.terrain.friction)
    terrain_cfg.gap = RIGID_GAP
    k = num_boxes(cfg.terrain)
    hf = None
    if hfield is not None:
        half = cfg.terrain.rough_size / 2
        hf = newton.Heightfield(
            data=hfield,
            nrow=hfield.shape[0],
            ncol=hfield.shape[1],
            hx=half,
            hy=half,
            min_z=0.0,
            max_z=float(max(hfield.max(), 1e-3)),
        )
    for w in range(cfg.num_worlds):
        scene.begin_world()
        scene.add_builder(robot_builder)
        for j in range(k):
            scene.add_shape_box(
                -1,
                xform=box_xform(layout.center[w, j], float(layout.pitch[w, j])),
                hx=float(layout.half[w, j, 0]),
                hy=float(layout.half[w, j, 1]),
                hz=float(layout.half[w, j, 2]),
                cfg=terrain_cfg,
            )
        if hf is not None:
            o = origin[w]
            scene.add_shape_heightfield(
                xform=wp.transform((float(o[0]), float(o[1]), float(o[2])), wp.quat_identity()),
                heightfield=hf,
                cfg=terrain_cfg,
                custom_attributes={"mujoco:hfield_base": 0.5},
            )
        scene.end_world()
    scene.add_ground_plane(cfg=terrain_cfg)
    return scene.finalize(device="cpu")


COSMETIC = {
    "shape_color": "the viewer's palette, by shape index",
    "shape_source_ptr": "the address of the heightfield object: the reference builds its own",
}


def _arrays(model):
    return {
        name: value.numpy()
        for name, value in vars(model).items()
        if isinstance(value, wp.array) and name not in COSMETIC
    }


@pytest.mark.parametrize(
    "mix", [{"flat": 0.2, "stairs_up": 0.4, "stairs_down": 0.4}, {"rough": 0.5, "incline_up": 0.5}]
)
def test_replicated_worlds_are_the_worlds_built_one_by_one(mix):
    cfg = SimConfig(num_worlds=6, terrain=TerrainConfig(mix=mix, num_steps=4, rough_samples=40))
    spec = get_robot("a1")
    params = sample_terrain(cfg.terrain, cfg.num_worlds, torch.Generator().manual_seed(1))
    layout = box_layout(params, cfg.terrain)
    hfield = fractal_heightfield(cfg.terrain, seed=0) if cfg.terrain.needs_heightfield else None
    origin = torch.rand(cfg.num_worlds, 3) if hfield is not None else None
    scene = build_scene(cfg, spec, params, layout, hfield, origin)
    reference = _world_by_world(cfg, spec, params, layout, hfield, origin)
    new, old = _arrays(scene.model), _arrays(reference)
    assert new.keys() == old.keys()
    for name in old:
        assert new[name].shape == old[name].shape, name
        if np.issubdtype(old[name].dtype, np.floating):
            np.testing.assert_allclose(new[name], old[name], atol=1e-6, err_msg=name)
        else:
            np.testing.assert_array_equal(new[name], old[name], err_msg=name)
    for name in ("shape_count", "body_count", "joint_count", "world_count"):
        assert getattr(scene.model, name) == getattr(reference, name), name
    assert set(scene.model.shape_collision_filter_pairs) == set(reference.shape_collision_filter_pairs)
    # the indices the simulator writes terrain through point at the boxes and heightfields
    types = scene.model.shape_type.numpy()
    assert (types[scene.box_shapes.flatten().numpy()] == int(newton.GeoType.BOX)).all()
    if scene.hfield_shapes is not None:
        assert (types[scene.hfield_shapes.numpy()] == int(newton.GeoType.HFIELD)).all()


def test_placing_new_terrain_rewrites_those_worlds_boxes_only():
    """A curriculum step (``place_terrain_shapes``) gives the chosen worlds the boxes a fresh build of
    their new terrain would have (pose, size and Newton's collision radius) and leaves the rest."""
    cfg = SimConfig(num_worlds=5, terrain=TerrainConfig(mix={"stairs_up": 0.5, "stairs_down": 0.5}, num_steps=4))
    spec = get_robot("a1")
    old = sample_terrain(cfg.terrain, cfg.num_worlds, torch.Generator().manual_seed(1))
    new = sample_terrain(cfg.terrain, cfg.num_worlds, torch.Generator().manual_seed(2))
    scene = build_scene(cfg, spec, old, box_layout(old, cfg.terrain), None, None)
    fresh = build_scene(cfg, spec, new, box_layout(new, cfg.terrain), None, None)
    names = ("shape_transform", "shape_scale", "shape_collision_radius")
    before = {n: getattr(scene.model, n).numpy().copy() for n in names}
    ids = torch.tensor([1, 3])
    place_terrain_shapes(scene.model, scene.box_shapes, box_layout(new.select(ids), cfg.terrain), None, None, ids)
    after = {n: getattr(scene.model, n).numpy() for n in names}
    want = {n: getattr(fresh.model, n).numpy() for n in names}
    moved = scene.box_shapes[ids].flatten().numpy()
    kept = scene.box_shapes[torch.tensor([0, 2, 4])].flatten().numpy()
    for name in names:
        np.testing.assert_allclose(after[name][moved], want[name][moved], atol=1e-6, err_msg=name)
        np.testing.assert_array_equal(after[name][kept], before[name][kept], err_msg=name)
    assert not np.allclose(before["shape_collision_radius"][moved], after["shape_collision_radius"][moved])
