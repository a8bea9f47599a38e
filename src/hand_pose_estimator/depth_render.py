"""Synthetic depth world: MuJoCo offscreen depth renders of a *human* hand, the object and the table,
seen by a pinhole depth camera, optionally through the stereo depth-sensor noise model of
:mod:`hand_pose_estimator.depth_noise` (docs/hpe.md).

The hand is :func:`~hand_pose_estimator.operator.hand_shape.human_hand_spec` (human bone lengths) with
skin-like thickness: every capsule radius and the palm's thickness are scaled by ``shape.scale`` times a
``thickness`` factor, and the forearm is lengthened so that the camera sees an arm entering the view.
It is driven by *model-order actions* (the joint targets named ``HandModel(hand_yaml).actuator_names``;
the human hand has the model's joints, so an action vector means the same pose on both).

Frames (REP 103/105): :class:`~hand_retarget_ros.model.skeleton.CameraExtrinsics` is the pose of the optical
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
    from hand_retarget_ros.model.hand_model import HandModel
    from hand_retarget_ros.model.scene import SceneConfig
    from hand_retarget_ros.model.skeleton import CameraExtrinsics
    from hand_pose_estimator.depth_noise import DepthNoise
    from hand_pose_estimator.depth_render import DepthRenderer, Intrinsics
    from hand_pose_estimator.operator.operator_camera import carried_object_poses
    from hand_pose_estimator.operator.hand_shape import HumanHandShape
    from hand_pose_estimator.operator.synthetic_operator import OperatorConfig, SyntheticOperator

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

import mujoco
import numpy as np

from hand_pose_estimator.depth_noise import DepthNoise
from hand_pose_estimator.operator.hand_shape import HumanHandShape, human_hand_spec
from hand_retarget_ros.config import DEFAULT_HAND
from hand_retarget_ros.model.hand_model import HandMapping
from hand_retarget_ros.model.intrinsics import Intrinsics  # re-exported: renders and their intrinsics travel together
from hand_retarget_ros.model.scene import SceneConfig, add_scene
from hand_retarget_ros.model.skeleton import CameraExtrinsics

CAMERA_NAME = "depth_optical"
#: optical frame -> MuJoCo camera frame: 180° about x (wxyz)
_Q_X180 = np.array([0.0, 1.0, 0.0, 0.0])


def _ensure_headless_gl() -> None:
    """When mujoco was imported before ``hand_retarget_ros`` could set ``MUJOCO_GL=egl`` (MUJOCO_GL unset:
    MuJoCo then picks GLFW, which needs an X display) and there is no display, use EGL: the same choice
    the package makes, for a process whose first import happened to be ``mujoco`` (e.g. a test conftest)."""
    try:
        from mujoco.rendering.classic import gl_context  # GL context module: after MUJOCO_GL is chosen
    except ImportError:
        return
    if (
        getattr(gl_context, "_MUJOCO_GL", "x") in ("", "glfw")
        and not os.environ.get("DISPLAY")
        and os.environ.get("PYOPENGL_PLATFORM", "egl").lower() == "egl"
        and "OpenGL.GL" not in sys.modules
    ):
        try:
            from mujoco.egl import GLContext  # GL context module: only when EGL is the choice
        except Exception:  # noqa: BLE001 - no EGL: Renderer() will raise its own error
            return
        gl_context.GLContext = GLContext


_ensure_headless_gl()


# --------------------------------------------------------------------------------------------------
# renderer
# --------------------------------------------------------------------------------------------------
def _mj_cam_quat(quat_wxyz_optical: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mulQuat(q, np.asarray(quat_wxyz_optical, float), _Q_X180)
    return q


def human_depth_spec(
    mjcf: str, shape: HumanHandShape, thickness: float = 1.1, forearm_length: float = 0.16
) -> mujoco.MjSpec:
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
    """MuJoCo offscreen depth (MUJOCO_GL=egl) of the *human* hand (hand_shape.human_hand_spec with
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

    def __init__(
        self,
        shape: HumanHandShape,
        intrinsics: Intrinsics,
        camera: CameraExtrinsics,
        scene: SceneConfig | None = None,
        noise: DepthNoise | None = None,
        *,
        hand_yaml: str = DEFAULT_HAND,
        thickness: float = 1.1,
        forearm_length: float = 0.16,
        min_range_m: float = 0.105,
        max_range_m: float = 1.5,
        seed: int = 0,
    ):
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
        for f in (
            mujoco.mjtRndFlag.mjRND_SHADOW,
            mujoco.mjtRndFlag.mjRND_REFLECTION,
            mujoco.mjtRndFlag.mjRND_SKYBOX,
            mujoco.mjtRndFlag.mjRND_FOG,
            mujoco.mjtRndFlag.mjRND_HAZE,
        ):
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
        for name in (
            "body_pos",
            "body_quat",
            "body_ipos",
            "body_iquat",
            "geom_size",
            "geom_pos",
            "geom_quat",
            "geom_rbound",
            "geom_aabb",
            "site_pos",
            "site_quat",
        ):
            getattr(m, name)[:] = getattr(new, name)
        self.shape, self.thickness = shape, thickness

    # --- rendering ----------------------------------------------------------------------------------
    def pose(self, actions: np.ndarray, object_pose: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Set the hand (model-order actions) and the object ((pos, quat wxyz) or a (7,) pos+quat row,
        world; default the scene's resting pose); returns the 21 ground-truth joints in the optical frame
        (MANO order)."""
        a = np.asarray(actions, float).reshape(-1)
        if a.shape != (len(self.actuator_names),):
            raise ValueError(
                f"expected {len(self.actuator_names)} actions ({self.actuator_names[0]} ...), got {a.shape}"
            )
        d = self.data
        d.qpos[self._qadr] = a
        if object_pose is None:
            pos, quat = self.scene.object_pos(), np.asarray(self.scene.object.quat, float)
        elif len(object_pose) == 7:  # a row of carried_object_poses
            pos, quat = np.asarray(object_pose[:3], float), np.asarray(object_pose[3:], float)
        else:
            pos, quat = (np.asarray(v, float) for v in object_pose)
        d.qpos[self._obj_qadr : self._obj_qadr + 3] = pos
        d.qpos[self._obj_qadr + 3 : self._obj_qadr + 7] = quat / np.linalg.norm(quat)
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_camlight(self.model, d)
        return self.camera.to_camera(d.site_xpos[self._sites])

    def render_metres(
        self, actions: np.ndarray, object_pose: tuple[np.ndarray, np.ndarray] | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Clean float32 depth in metres (0 = no geometry or out of range) and the (21, 3) joints."""
        joints = self.pose(actions, object_pose)
        r = self._renderer
        r.update_scene(self.data, camera=self._cam)
        z = r.render()
        z = np.where((z >= self.min_range_m) & (z <= self.max_range_m), z, 0.0).astype(np.float32)
        return z, joints

    def render(
        self,
        actions: np.ndarray,
        object_pose: tuple[np.ndarray, np.ndarray] | None = None,
        rng: np.random.Generator | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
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


__all__ = [
    "Intrinsics",
    "DepthRenderer",
    "human_depth_spec",
    "metres_to_mm",
    "mm_to_metres",
    "random_thickness",
]
