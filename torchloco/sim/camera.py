"""Egocentric camera on the trunk: depth and grayscale per world, rendered on demand.

Newton's ``SensorCamera`` ray-traces the model's shapes (CPU or CUDA). Render at the camera rate
(15 Hz in the paper), not every control step: it is far costlier than a physics step.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import warp as wp

from newton.sensors import SensorCamera
from torchloco.sim.config import CameraConfig
from torchloco.sim.math import matrix_to_quat


def mount_rotation(pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """``xyzw`` rotation from the camera frame (looks along -Z, +Y up) to the trunk frame
    (x forward, z up), tilted down by ``pitch`` and turned by ``yaw`` [rad]."""
    base = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # columns: cam X, Y, Z in trunk
    cp, sp, cy, sy = math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw)
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])  # +pitch turns +x towards -z (down)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    return matrix_to_quat((rz @ ry @ base).tolist())


@wp.kernel
def _mount_kernel(
    body_q: wp.array(dtype=wp.transform),
    bodies: wp.array(dtype=int),
    mount: wp.transform,
    out: wp.array(dtype=wp.transformf),
):
    i = wp.tid()
    out[i] = wp.transform_multiply(body_q[bodies[i]], mount)


@wp.kernel
def _to_gray(color: wp.array3d(dtype=wp.uint32), gray: wp.array3d(dtype=wp.uint8)):
    v, y, x = wp.tid()
    c = color[v, y, x]
    r = float(c & wp.uint32(255))
    g = float((c >> wp.uint32(8)) & wp.uint32(255))
    b = float((c >> wp.uint32(16)) & wp.uint32(255))
    gray[v, y, x] = wp.uint8(wp.clamp(0.299 * r + 0.587 * g + 0.114 * b, 0.0, 255.0))


class EgocentricCamera:
    """One camera per world, fixed to the trunk at ``cfg.mount_pos`` with ``cfg.pitch`` / ``cfg.yaw``."""

    def __init__(self, sim, cfg: CameraConfig):
        self.sim, self.cfg = sim, cfg
        model, dev = sim.model, sim.wp_device
        n = sim.num_worlds
        self.sensor = SensorCamera(model)
        # Light from above and behind the robot so that risers (facing -x) and treads differ in
        # brightness, a brighter sky than the default, and a checkerboard on the static terrain
        # shapes: texture gives the vision module something to see on flat ground too.
        self.sensor.create_default_light(enable_shadows=False, direction=wp.vec3f(0.45, 0.2, -0.87))
        self.sensor.set_ambient_light((0.35, 0.35, 0.37), (0.1, 0.1, 0.1))
        static = np.flatnonzero(model.shape_body.numpy() == -1)
        self.sensor.assign_checkerboard_material(shape_indices=static, resolution=64, checker_size=8)
        self.sensor.default_render_config.enable_textures = True
        self.rays = SensorCamera.compute_camera_rays_pinhole(
            cfg.width, cfg.height, camera_fov=math.radians(cfg.fov_y), device=dev
        )
        trunks = [w * sim.idx.bodies_per_world + sim.idx.trunk_body for w in range(n)]
        self._trunks = wp.array(trunks, dtype=int, device=dev)
        self._transforms = wp.empty(n, dtype=wp.transformf, device=dev)
        self._color = self.sensor.allocate_image_color(n, cfg.width, cfg.height)
        self._depth = self.sensor.allocate_image_depth_forward(n, cfg.width, cfg.height)
        self._gray = wp.empty((n, cfg.height, cfg.width), dtype=wp.uint8, device=dev)
        self.set_mount(cfg.pitch, cfg.yaw)

    def set_mount(self, pitch: float | None = None, yaw: float | None = None) -> None:
        """Re-aim the camera (the prism test turns it by ~30 degrees of yaw)."""
        if pitch is not None:
            self.cfg.pitch = float(pitch)
        if yaw is not None:
            self.cfg.yaw = float(yaw)
        q = mount_rotation(self.cfg.pitch, self.cfg.yaw)
        self._mount = wp.transform(self.cfg.mount_pos, q)

    def render(self) -> dict[str, torch.Tensor]:
        """Render every world; returns ``depth`` [m] float32 ``[N, H, W]`` and ``gray`` uint8 ``[N, H, W]``."""
        sim = self.sim
        wp.launch(
            _mount_kernel,
            dim=sim.num_worlds,
            inputs=[sim.state.body_q, self._trunks, self._mount],
            outputs=[self._transforms],
            device=sim.wp_device,
        )
        sim.model.bvh_refit_shapes(sim.state)
        self.sensor.update(
            sim.state,
            self._transforms,
            self.rays,
            color_image=self._color,
            forward_depth_image=self._depth,
            sync_deformables=False,
        )
        wp.launch(
            _to_gray,
            dim=(sim.num_worlds, self.cfg.height, self.cfg.width),
            inputs=[self._color],
            outputs=[self._gray],
            device=sim.wp_device,
        )
        depth = wp.to_torch(self._depth)
        depth = torch.where(
            (depth > 0) & torch.isfinite(depth),
            depth.clamp(max=self.cfg.max_depth),
            torch.full_like(depth, self.cfg.max_depth),
        )
        return {"depth": depth.clone(), "gray": wp.to_torch(self._gray).clone()}
