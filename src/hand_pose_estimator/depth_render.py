"""Synthetic depth world: MuJoCo offscreen depth renders of a *human* hand, the object and the table,
seen by a pinhole depth camera, with a stereo depth-sensor noise model (docs/hpe.md).

The hand is :func:`~hand_pose_estimator.synthetic_operator.human_hand_spec` (human bone lengths) with
skin-like thickness: every capsule radius and the palm's thickness are scaled by ``shape.scale`` times a
``thickness`` factor, and the forearm is lengthened so that the camera sees an arm entering the view.
It is driven by *model-order actions* (the joint targets named ``HandModel(hand_yaml).actuator_names``;
the human hand has the model's joints, so an action vector means the same pose on both).

Frames (REP 103/105): :class:`~hand_retarget_ros.skeleton.CameraExtrinsics` is the pose of the optical
frame (z forward, x right, y down) in the world (z up). A MuJoCo camera looks along its -z with y up,
so its orientation is the optical frame's rotated by 180° about x. MuJoCo's depth buffer, as
``mujoco.Renderer`` returns it (``enable_depth_rendering``), is the metric z-depth along the optical
axis (not the ray length): a fronto-parallel plane renders as one constant value. The depth image is
returned as uint16 millimetres, 0 = invalid (no geometry, nearer than ``min_range_m`` or beyond
``max_range_m``, or dropped by the noise model) — the ``16UC1`` convention of REP 118.

Intrinsics: the MuJoCo camera gets ``resolution`` + ``focal_pixel`` + ``principal_pixel``
(``sensor_size`` set), so fx != fy and an off-centre principal point render exactly; the pixel
convention is OpenCV/ROS (pixel (u, v) has its centre at integer coordinates, the image centre is at
((W-1)/2, (H-1)/2)). No lens distortion (plumb_bob with D = 0).

Render time, 320x240, the MPL-derived human hand + sphere + table, llvmpipe (software EGL, no GPU), over
the 330 frames of a synthetic demonstration on this project's shared 2-core machine:

=========================  ==================  ==============================  ==============================
per frame                  CPU (process time)  wall, load average ~3.5         wall, load average ~6.4
=========================  ==================  ==============================  ==============================
``render_metres`` (clean)  11 ms               9 ms (p90 10)                   30 ms (p90 37)
``render`` + DepthNoise    20 ms               24 ms (p90 34)                  68 ms (p90 92)
=========================  ==================  ==============================  ==============================

(noise alone ~9 ms CPU; ``set_shape`` ~5 ms; the first ``DepthRenderer`` ~0.4 s for the EGL context.) A GPU
EGL device renders much faster; the noise model is numpy on one core either way.

Example::

    import numpy as np
    from hand_retarget_ros.hand_model import HandModel
    from hand_retarget_ros.scene import SceneConfig
    from hand_retarget_ros.skeleton import CameraExtrinsics
    from hand_pose_estimator.depth_render import DepthNoise, DepthRenderer, Intrinsics, carried_object_poses
    from hand_pose_estimator.synthetic_operator import HumanHandShape, OperatorConfig, SyntheticOperator

    scene = SceneConfig()
    demo = SyntheticOperator(HandModel("hands/mpl_right.yaml", scene)).generate(OperatorConfig(seed=3))
    r = DepthRenderer(demo.shape, Intrinsics(), CameraExtrinsics(), scene, DepthNoise(), seed=3)
    poses = carried_object_poses(demo, r.actuator_names)
    depth_mm, joints_cam = r.render(demo.intent[40], object_pose=poses[40])   # (240, 320) uint16, (21, 3)
    uv = r.intrinsics.project(joints_cam)                                      # pixel of each joint
    r.set_shape(HumanHandShape.random(np.random.default_rng(1)), thickness=1.2)  # new hand, same GL context
    r.close()
"""
from __future__ import annotations

import os
import sys
from dataclasses import dataclass, replace

import hand_retarget_ros  # noqa: F401  (sets MUJOCO_GL=egl before mujoco is imported)
import cv2
import mujoco
import numpy as np

from hand_retarget_ros.hand_model import HandMapping
from hand_retarget_ros.scene import SceneConfig, add_scene
from hand_retarget_ros.skeleton import CameraExtrinsics

from .intrinsics import Intrinsics
from .synthetic_operator import Demonstration, HumanHandShape, human_hand_spec

__all__ = ["Intrinsics"]  # re-exported: renders and their intrinsics travel together

DEFAULT_HAND = "hands/mpl_right.yaml"
CAMERA_NAME = "depth_optical"
#: optical frame -> MuJoCo camera frame: 180° about x (wxyz)
_Q_X180 = np.array([0.0, 1.0, 0.0, 0.0])


def _ensure_headless_gl() -> None:
    """When mujoco was imported before ``hand_retarget_ros`` could set ``MUJOCO_GL=egl`` (MUJOCO_GL unset:
    MuJoCo then picks GLFW, which needs an X display) and there is no display, use EGL: the same choice
    the package makes, for a process whose first import happened to be ``mujoco`` (e.g. a test conftest)."""
    try:
        from mujoco.rendering.classic import gl_context
    except ImportError:
        return
    if (getattr(gl_context, "_MUJOCO_GL", "x") in ("", "glfw") and not os.environ.get("DISPLAY")
            and os.environ.get("PYOPENGL_PLATFORM", "egl").lower() == "egl" and "OpenGL.GL" not in sys.modules):
        try:
            from mujoco.egl import GLContext
        except Exception:  # noqa: BLE001 - no EGL: Renderer() will raise its own error
            return
        gl_context.GLContext = GLContext


_ensure_headless_gl()


# --------------------------------------------------------------------------------------------------
# sensor noise
# --------------------------------------------------------------------------------------------------
@dataclass
class DepthNoise:
    """Active-stereo depth sensor model (RealSense D435-like at 0.3-0.8 m), applied to a clean depth
    image in metres. In order:

    1. *stereo occlusion shadow*: pixels of the reference (left) imager that the right imager, at
       ``baseline_m`` along +x, cannot see, i.e. the invalid band on the left of foreground objects;
       exact per row from the disparities (a reverse running maximum, no loops);
    2. *edges*: pixels next to a depth jump > ``edge_jump_m`` (dilated by ``edge_width_px``) are
       dropped with probability ``edge_prob``;
    3. *oblique surfaces*: the surface normal from the back-projected depth gradients; drop probability
       rises linearly from 0 at ``oblique_start_deg`` to ``oblique_prob`` at ``oblique_full_deg`` between
       normal and viewing ray;
    4. *speckle*: seeds with probability ``speckle_prob`` grown to 3x3 blobs, plus single-pixel dropout
       ``dropout_prob``, plus low-frequency holes (``patch_prob`` of the area, ``patch_px`` wide), the
       stand-in for IR-dark or specular patches (the renderer knows no materials);
    5. *depth noise and quantisation*: disparity d = ``focal_px``·b/z gets Gaussian noise
       ``sigma_disparity_px`` and is rounded to ``disparity_step_px``, so both the noise and the step
       between depth levels grow as z² (Δz ≈ z²·Δd/(f·b): 0.5 mm at 0.3 m, 1.5 mm at 0.5 m, 3.7 mm at
       0.8 m for the defaults); then a small depth-independent Gaussian ``sigma_depth_m``.

    ``focal_px`` is the stereo matcher's focal length at its native resolution (D435 depth at 848x480:
    about 425 px), independent of the resolution the image is rendered at. ``apply`` returns float32
    metres, 0 = invalid; invalid input pixels (0) stay invalid.
    """

    baseline_m: float = 0.050
    focal_px: float = 425.0
    sigma_disparity_px: float = 0.05
    disparity_step_px: float = 0.125
    sigma_depth_m: float = 0.0003
    shadow: bool = True
    edge_jump_m: float = 0.015
    edge_width_px: int = 1
    edge_prob: float = 0.6
    oblique_start_deg: float = 65.0
    oblique_full_deg: float = 85.0
    oblique_prob: float = 0.9
    speckle_prob: float = 0.001
    dropout_prob: float = 0.002
    patch_prob: float = 0.01
    patch_px: int = 12

    @classmethod
    def none(cls) -> "DepthNoise":
        """A model that changes nothing (for tests and ablations)."""
        return cls(sigma_disparity_px=0.0, disparity_step_px=0.0, sigma_depth_m=0.0, shadow=False, edge_prob=0.0,
                   oblique_prob=0.0, speckle_prob=0.0, dropout_prob=0.0, patch_prob=0.0)

    def scaled(self, factor: float) -> "DepthNoise":
        """Every noise magnitude and probability times ``factor`` (augmentation strength)."""
        f = float(factor)
        return replace(self, sigma_disparity_px=self.sigma_disparity_px * f, sigma_depth_m=self.sigma_depth_m * f,
                       edge_prob=min(1.0, self.edge_prob * f), oblique_prob=min(1.0, self.oblique_prob * f),
                       speckle_prob=self.speckle_prob * f, dropout_prob=self.dropout_prob * f,
                       patch_prob=self.patch_prob * f)

    def apply(self, depth_m: np.ndarray, rng: np.random.Generator,
              intrinsics: Intrinsics | None = None) -> np.ndarray:
        """Noisy copy of an (H, W) depth image in metres (0 = invalid); ``intrinsics`` of the image
        (default: :class:`Intrinsics` scaled to its size)."""
        z = np.asarray(depth_m, np.float32)
        h, w = z.shape
        k = intrinsics if intrinsics is not None else Intrinsics().scaled(w, h)
        valid = z > 0
        u = rng.random((4, h, w), np.float32)  # one draw for every per-pixel decision
        drop = np.zeros((h, w), bool)
        if self.shadow and self.baseline_m > 0:
            drop |= self._shadow(z, valid, k.fx)
        if self.edge_prob > 0:
            drop |= self._edges(z, valid) & (u[0] < self.edge_prob)
        if self.oblique_prob > 0:
            p = self.oblique_prob * np.clip((self._view_angle_deg(z, k) - self.oblique_start_deg)
                                            / max(self.oblique_full_deg - self.oblique_start_deg, 1e-6), 0, 1)
            drop |= u[1] < p
        if self.speckle_prob > 0:
            seeds = (u[2] < self.speckle_prob).astype(np.uint8)
            drop |= cv2.dilate(seeds, np.ones((3, 3), np.uint8)).astype(bool)
        if self.dropout_prob > 0:
            drop |= u[3] > 1.0 - self.dropout_prob
        if self.patch_prob > 0:
            drop |= self._patches(h, w, rng)
        keep = valid & ~drop
        fb = np.float32(self.focal_px * self.baseline_m)
        out = z
        if self.sigma_disparity_px > 0 or self.disparity_step_px > 0:
            d = fb / np.where(keep, z, np.float32(1.0))
            if self.sigma_disparity_px > 0:
                d += rng.standard_normal((h, w), np.float32) * np.float32(self.sigma_disparity_px)
            if self.disparity_step_px > 0:
                step = np.float32(self.disparity_step_px)
                d = np.round(d / step) * step
            keep &= d > 0
            out = fb / np.where(keep, d, np.float32(1.0))
        if self.sigma_depth_m > 0:
            out = out + rng.standard_normal((h, w), np.float32) * np.float32(self.sigma_depth_m)
        keep &= out > 0
        return np.where(keep, out, np.float32(0.0)).astype(np.float32, copy=False)

    # --- pieces ----------------------------------------------------------------------------------
    def _shadow(self, z: np.ndarray, valid: np.ndarray, fx: float) -> np.ndarray:
        """Pixels hidden from the right imager: background at u is occluded by a foreground pixel u2 > u
        when u2 - d(u2) <= u - d(u), i.e. max_{u2>u}(d(u2) - u2) > d(u) - u (d in image pixels)."""
        h, w = z.shape
        d = np.where(valid, fx * self.baseline_m / np.where(valid, z, 1.0), 0.0)
        key = np.where(valid, d - np.arange(w, dtype=np.float32)[None, :], -np.inf)
        right_max = np.full_like(key, -np.inf)
        right_max[:, :-1] = np.maximum.accumulate(key[:, ::-1], axis=1)[:, ::-1][:, 1:]
        return valid & (right_max > key + 0.5)

    def _edges(self, z: np.ndarray, valid: np.ndarray) -> np.ndarray:
        jump = np.zeros_like(z)
        both = valid[:, 1:] & valid[:, :-1]
        dx = np.where(both, np.abs(z[:, 1:] - z[:, :-1]), 0.0)
        jump[:, 1:] = np.maximum(jump[:, 1:], dx)
        jump[:, :-1] = np.maximum(jump[:, :-1], dx)
        both = valid[1:] & valid[:-1]
        dy = np.where(both, np.abs(z[1:] - z[:-1]), 0.0)
        jump[1:] = np.maximum(jump[1:], dy)
        jump[:-1] = np.maximum(jump[:-1], dy)
        edge = (jump > self.edge_jump_m).astype(np.uint8)
        if self.edge_width_px > 0:
            n = 2 * int(self.edge_width_px) + 1
            edge = cv2.dilate(edge, np.ones((n, n), np.uint8))
        return edge.astype(bool) & valid

    @staticmethod
    def _view_angle_deg(z: np.ndarray, k: Intrinsics) -> np.ndarray:
        """Angle between the surface normal and the viewing ray, degrees (0 where the depth is invalid).

        With P(u, v) = z·r, r = ((u-cx)/fx, (v-cy)/fy, 1), the normal ∂P/∂u × ∂P/∂v is proportional to
        n = (-fx·z_u, -fy·z_v, a·fx·z_u + b·fy·z_v + z) and n·r = z, so cos θ = z / (|n| |r|): closed form
        from central depth differences, no cross products."""
        h, w = z.shape
        zu = np.zeros_like(z)
        zv = np.zeros_like(z)
        zu[:, 1:-1] = (z[:, 2:] - z[:, :-2]) * 0.5
        zv[1:-1] = (z[2:] - z[:-2]) * 0.5
        a = ((np.arange(w, dtype=np.float32) - k.cx) / k.fx)[None, :]
        b = ((np.arange(h, dtype=np.float32) - k.cy) / k.fy)[:, None]
        gx, gy = zu * np.float32(k.fx), zv * np.float32(k.fy)
        n2 = gx * gx + gy * gy + (a * gx + b * gy + z) ** 2
        cos = z / np.sqrt(n2 * (a * a + b * b + 1.0) + 1e-12)
        ang = np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))
        return np.where(z > 0, ang, 0.0)

    def _patches(self, h: int, w: int, rng: np.random.Generator) -> np.ndarray:
        s = max(int(self.patch_px), 1)
        low = rng.random((h // s + 2, w // s + 2)).astype(np.float32)
        up = cv2.resize(low, (w + 2 * s, h + 2 * s), interpolation=cv2.INTER_LINEAR)[s:s + h, s:s + w]
        # the lowest patch_prob quantile of a smooth random field: blobs covering that share of the image
        return up < np.quantile(up[::3, ::3], min(self.patch_prob, 1.0))


# --------------------------------------------------------------------------------------------------
# renderer
# --------------------------------------------------------------------------------------------------
def _mj_cam_quat(quat_wxyz_optical: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mulQuat(q, np.asarray(quat_wxyz_optical, float), _Q_X180)
    return q


def human_depth_spec(mjcf: str, shape: HumanHandShape, thickness: float = 1.1,
                     forearm_length: float = 0.16) -> mujoco.MjSpec:
    """:func:`human_hand_spec` with skin-like volume: capsule radii and the palm's thickness (its x half
    size, the palmar normal) times ``shape.scale * thickness``; the forearm capsule runs ``forearm_length``
    back from the wrist (a depth camera sees the arm). Sites stay where the bones are."""
    spec = human_hand_spec(mjcf, shape)
    f = float(shape.scale) * float(thickness)
    for g in spec.geoms:
        if g.type == mujoco.mjtGeom.mjGEOM_CAPSULE:
            g.size = [g.size[0] * f, g.size[1], g.size[2]]
    palm = spec.geom("palm")
    if palm is not None:
        palm.size = [palm.size[0] * float(thickness), palm.size[1], palm.size[2]]
    arm = spec.geom("forearm")
    if arm is not None and forearm_length > 0:
        ft = np.array(arm.fromto, float)
        a, b = ft[:3], ft[3:]
        axis = (a - b) / max(np.linalg.norm(a - b), 1e-9)  # from the wrist end back along the arm
        arm.fromto = list(b + axis * float(forearm_length)) + list(b)
    return spec


class DepthRenderer:
    """MuJoCo offscreen depth (MUJOCO_GL=egl) of the *human* hand (synthetic_operator.human_hand_spec with
    thicker capsules), the object and the table, seen by the camera at CameraExtrinsics.

    Args:
        shape: human bone lengths (``HumanHandShape.random(rng)`` for variety).
        intrinsics: the depth image's pinhole model (any fx, fy, cx, cy render exactly).
        camera: pose of the optical frame in the world.
        scene: table and object (shape, size, default pose); default ``SceneConfig()``.
        noise: sensor model applied by :meth:`render`; None = clean depth.
        hand_yaml: hand mapping whose MJCF, keypoint sites and actuator order are used.
        thickness: skin thickness factor on top of ``shape.scale`` (random: :func:`random_thickness`).
        forearm_length: m of visible forearm behind the wrist.
        min_range_m, max_range_m: depth outside this band is invalid (0).
        seed: seed of the generator the noise uses when ``render`` gets no ``rng``.

    Not thread safe; the GL context belongs to the thread that created the renderer.
    """

    def __init__(self, shape: HumanHandShape, intrinsics: Intrinsics, camera: CameraExtrinsics,
                 scene: SceneConfig | None = None, noise: DepthNoise | None = None, *,
                 hand_yaml: str = DEFAULT_HAND, thickness: float = 1.1, forearm_length: float = 0.16,
                 min_range_m: float = 0.105, max_range_m: float = 1.5, seed: int = 0):
        self.intrinsics = intrinsics
        self.scene = scene if scene is not None else SceneConfig()
        self.noise = noise
        self.min_range_m, self.max_range_m = float(min_range_m), float(max_range_m)
        if not 0 <= self.min_range_m < self.max_range_m:
            raise ValueError(f"need 0 <= min_range_m < max_range_m, got {min_range_m}, {max_range_m}")
        self.mapping = HandMapping.from_yaml(hand_yaml)
        if not self.mapping.actuators:
            raise ValueError(f"{hand_yaml}: the hand mapping must list its actuators (action order)")
        if not all(isinstance(k, str) for k in self.mapping.keypoints):
            raise ValueError(f"{hand_yaml}: DepthRenderer needs the 21 keypoints as MJCF site names")
        self.actuator_names: list[str] = list(self.mapping.actuators)
        self.shape, self.thickness, self.forearm_length = shape, float(thickness), float(forearm_length)
        self.model = self._compile(shape, self.thickness)
        m = self.model
        self._qadr = np.array([m.jnt_qposadr[self._id(mujoco.mjtObj.mjOBJ_JOINT, n)] for n in self.actuator_names])
        self._sites = np.array([self._id(mujoco.mjtObj.mjOBJ_SITE, s) for s in self.mapping.keypoints])
        obj = self._id(mujoco.mjtObj.mjOBJ_BODY, "object")
        self._obj_qadr = int(m.jnt_qposadr[m.body_jntadr[obj]])
        self._cam = self._id(mujoco.mjtObj.mjOBJ_CAMERA, CAMERA_NAME)
        self.data = mujoco.MjData(m)
        self.camera = camera
        self.rng = np.random.default_rng(seed)
        self._renderer = mujoco.Renderer(m, intrinsics.height, intrinsics.width)
        self._renderer.enable_depth_rendering()
        flags = self._renderer.scene.flags  # depth needs none of the lighting passes
        for f in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION, mujoco.mjtRndFlag.mjRND_SKYBOX,
                  mujoco.mjtRndFlag.mjRND_FOG, mujoco.mjtRndFlag.mjRND_HAZE):
            flags[f] = False

    # --- model ------------------------------------------------------------------------------------
    def _id(self, kind: mujoco.mjtObj, name: str) -> int:
        i = mujoco.mj_name2id(self.model, kind, name) if hasattr(self, "model") else -1
        if i < 0:
            raise ValueError(f"{name!r} ({kind.name}) not in the human hand model")
        return i

    def _compile(self, shape: HumanHandShape, thickness: float) -> mujoco.MjModel:
        k = self.intrinsics
        spec = human_depth_spec(str(self.mapping.mjcf), shape, thickness, self.forearm_length)
        add_scene(spec, self.scene)
        cam = spec.worldbody.add_camera(name=CAMERA_NAME)
        cam.resolution = [k.width, k.height]
        cam.sensor_size = [k.width * 1e-3, k.height * 1e-3]  # any pixel pitch: only the ratios matter
        cam.focal_pixel = [k.fx, k.fy]
        # MuJoCo's principal offset, measured (test_depth_render): the projection lands at
        # ((W-1)/2 - px, (H-1)/2 - py) in OpenCV pixel coordinates, on both axes
        cam.principal_pixel = [(k.width - 1) / 2.0 - k.cx, (k.height - 1) / 2.0 - k.cy]
        spec.visual.global_.offwidth = max(spec.visual.global_.offwidth, k.width)
        spec.visual.global_.offheight = max(spec.visual.global_.offheight, k.height)
        m = spec.compile()
        # clip planes in metres: extent 1 so that znear/zfar are absolute
        m.stat.extent = 1.0
        m.vis.map.znear = min(0.02, self.min_range_m * 0.5) if self.min_range_m > 0 else 0.02
        m.vis.map.zfar = max(4.0, 2.0 * self.max_range_m)
        return m

    @property
    def camera(self) -> CameraExtrinsics:
        return self._camera

    @camera.setter
    def camera(self, cam: CameraExtrinsics) -> None:
        """Move the camera (e.g. viewpoint augmentation); takes effect at the next render."""
        self._camera = cam
        self.model.cam_pos[self._cam] = np.asarray(cam.position, float)
        self.model.cam_quat[self._cam] = _mj_cam_quat(cam.quat_wxyz)

    def set_shape(self, shape: HumanHandShape, thickness: float | None = None) -> None:
        """Switch to another human hand (bone lengths, thickness) in place: the new model's geometry is
        copied into the compiled one (same topology), so the GL context is kept (cheap: ~5 ms)."""
        thickness = self.thickness if thickness is None else float(thickness)
        new = self._compile(shape, thickness)
        m = self.model
        for name in ("body_pos", "body_quat", "body_ipos", "body_iquat", "geom_size", "geom_pos", "geom_quat",
                     "geom_rbound", "geom_aabb", "site_pos", "site_quat"):
            getattr(m, name)[:] = getattr(new, name)
        self.shape, self.thickness = shape, thickness

    # --- rendering ----------------------------------------------------------------------------------
    def pose(self, actions: np.ndarray, object_pose: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Set the hand (model-order actions) and the object ((pos, quat wxyz) or a (7,) pos+quat row,
        world; default the scene's resting pose); returns the 21 ground-truth joints in the optical frame
        (MANO order)."""
        a = np.asarray(actions, float).reshape(-1)
        if a.shape != (len(self.actuator_names),):
            raise ValueError(f"expected {len(self.actuator_names)} actions ({self.actuator_names[0]} ...), "
                             f"got {a.shape}")
        d = self.data
        d.qpos[self._qadr] = a
        if object_pose is None:
            pos, quat = self.scene.object_pos(), np.asarray(self.scene.object.quat, float)
        elif len(object_pose) == 7:  # a row of carried_object_poses
            pos, quat = np.asarray(object_pose[:3], float), np.asarray(object_pose[3:], float)
        else:
            pos, quat = (np.asarray(v, float) for v in object_pose)
        d.qpos[self._obj_qadr:self._obj_qadr + 3] = pos
        d.qpos[self._obj_qadr + 3:self._obj_qadr + 7] = quat / np.linalg.norm(quat)
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_camlight(self.model, d)
        return self.camera.to_camera(d.site_xpos[self._sites])

    def render_metres(self, actions: np.ndarray,
                      object_pose: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Clean float32 depth in metres (0 = no geometry or out of range) and the (21, 3) joints."""
        joints = self.pose(actions, object_pose)
        r = self._renderer
        r.update_scene(self.data, camera=self._cam)
        z = r.render()
        z = np.where((z >= self.min_range_m) & (z <= self.max_range_m), z, 0.0).astype(np.float32)
        return z, joints

    def render(self, actions: np.ndarray, object_pose: tuple[np.ndarray, np.ndarray] | None = None,
               rng: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(depth uint16 millimetres (H, W), 0 = invalid; ground-truth 21 joints (21, 3) in the camera
        optical frame, metres, MANO order) for model-order actions (HandModel.actuator_names)."""
        z, joints = self.render_metres(actions, object_pose)
        if self.noise is not None:
            z = self.noise.apply(z, self.rng if rng is None else rng, self.intrinsics)
            z[(z < self.min_range_m) | (z > self.max_range_m)] = 0.0
        return metres_to_mm(z), joints

    def close(self) -> None:
        """Free the GL context."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> "DepthRenderer":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --------------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------------
def metres_to_mm(depth_m: np.ndarray) -> np.ndarray:
    """uint16 millimetres (rounded; 0 stays 0 = invalid; clipped at 65.535 m)."""
    return np.clip(np.rint(np.asarray(depth_m, np.float32) * 1000.0), 0, 65535).astype(np.uint16)


def mm_to_metres(depth_mm: np.ndarray) -> np.ndarray:
    return np.asarray(depth_mm, np.float32) * np.float32(1e-3)


def random_thickness(rng: np.random.Generator, low: float = 0.95, high: float = 1.3) -> float:
    """A skin thickness factor for :class:`DepthRenderer` (slender to chunky hands)."""
    return float(rng.uniform(low, high))


def carried_object_poses(demo: Demonstration, actuator_names: list[str]) -> np.ndarray:
    """(T, 7) object pose per frame (pos xyz + quat wxyz, world) for a demonstration: the object rests
    at ``demo.object_pos`` until the hand's lowest point (the grasp) and then rises and moves with the
    hand base (the operator lifts it), so that renders of the lift phase show the object in the hand."""
    a = np.asarray(demo.intent)
    base = a[:, [actuator_names.index(n) for n in ("base_x", "base_y", "base_z")]]
    z = base[:, 2]
    t_grasp = int(len(z) - 1 - np.argmin(z[::-1]))  # last frame at the lowest base height
    off = np.zeros_like(base)
    off[t_grasp:] = base[t_grasp:] - base[t_grasp]
    off[:, 2] = np.maximum(off[:, 2], 0.0)
    pos = demo.object_pos[None, :] + off
    quat = np.repeat(np.asarray(demo.object_quat, float)[None], len(a), axis=0)
    return np.concatenate([pos, quat], axis=1)


__all__ = ["Intrinsics", "DepthNoise", "DepthRenderer", "human_depth_spec", "metres_to_mm", "mm_to_metres",
           "random_thickness", "carried_object_poses", "DEFAULT_HAND"]


class OperatorCamera:
    """A synthetic operator's demonstration as the depth camera sees it: one :class:`DepthRenderer` (one GL
    context) re-shaped per demonstration, with the demonstration's human hand shape, a skin thickness seeded
    by the operator seed, and the object carried by the hand (:func:`carried_object_poses`). Shared by
    camera_node's synthetic source and ``hand-retarget synth --noise depth-hpe``, so both see the same frames.

    ``load(seed)`` generates and shows the demonstration of ``OperatorConfig(seed, rate_hz)``; ``frame(k)``
    renders its frame ``k``: (depth uint16 mm, ground-truth joints (21, 3) in the optical frame).
    """

    def __init__(self, hand, intrinsics: Intrinsics, camera: CameraExtrinsics, scene: SceneConfig,
                 noise: DepthNoise | None, rate_hz: float, *, hand_yaml: str = DEFAULT_HAND,
                 max_range_m: float = 1.5):
        from .synthetic_operator import SyntheticOperator

        self.hand, self.intrinsics, self.camera, self.scene = hand, intrinsics, camera, scene
        self.operator = SyntheticOperator(hand)
        self.noise, self.rate_hz, self.hand_yaml, self.max_range_m = noise, float(rate_hz), hand_yaml, max_range_m
        self.renderer: DepthRenderer | None = None
        self.seed: int | None = None

    def load(self, seed: int) -> Demonstration:
        from .synthetic_operator import OperatorConfig

        self.demo = self.operator.generate(OperatorConfig(seed=int(seed), rate_hz=self.rate_hz))
        self.poses = carried_object_poses(self.demo, self.hand.actuator_names)
        self.thickness = random_thickness(np.random.default_rng([int(seed), 1]))
        if self.renderer is None:
            self.renderer = DepthRenderer(self.demo.shape, self.intrinsics, self.camera, self.scene, self.noise,
                                          hand_yaml=self.hand_yaml, thickness=self.thickness,
                                          max_range_m=self.max_range_m, seed=int(seed))
        else:
            self.renderer.set_shape(self.demo.shape, self.thickness)
            self.renderer.rng = np.random.default_rng(int(seed))
        self.seed = int(seed)
        return self.demo

    def __len__(self) -> int:
        return len(self.demo.intent)

    def frame(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        assert self.renderer is not None, "load(seed) first"
        return self.renderer.render(self.demo.intent[k], self.poses[k])

    def close(self) -> None:
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None

