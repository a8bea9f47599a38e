"""Synthetic depth renderer (MuJoCo EGL) and the depth sensor noise model (docs/hpe.md)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hand_pose_estimator.depth_noise import DepthNoise
from hand_pose_estimator.depth_render import CAMERA_NAME, DepthRenderer, Intrinsics, metres_to_mm
from hand_pose_estimator.operator.hand_shape import HumanHandShape
from hand_pose_estimator.operator.operator_camera import carried_object_poses
from hand_pose_estimator.operator.synthetic_operator import OperatorConfig, SyntheticOperator
from hand_retarget_ros.config import find_config
from hand_retarget_ros.model.hand_model import HandModel
from hand_retarget_ros.model.scene import ObjectConfig, SceneConfig
from hand_retarget_ros.model.skeleton import CameraExtrinsics, look_at_quat


@pytest.fixture(scope="module")
def world():
    scene = SceneConfig()
    hand = HandModel("hands/mpl_right.yaml", scene)
    demo = SyntheticOperator(hand).generate(OperatorConfig(seed=0))
    r = DepthRenderer(demo.shape, Intrinsics(), CameraExtrinsics(), scene)
    yield hand, demo, r
    r.close()


def test_action_order_is_the_models(world):
    hand, _, r = world
    assert r.actuator_names == hand.actuator_names
    with pytest.raises(ValueError, match="expected 29 actions"):
        r.pose(np.zeros(5))


def test_hand_and_object_where_the_ground_truth_projects(world):
    _, demo, r = world
    poses = carried_object_poses(demo, r.actuator_names)
    cam = r.camera
    for k in (0, len(demo.intent) // 2, len(demo.intent) - 1):
        z, joints = r.render_metres(demo.intent[k], poses[k])
        assert z.shape == (240, 320) and z.dtype == np.float32
        # the renderer's human hand is the operator's: same ground truth
        np.testing.assert_allclose(joints, cam.to_camera(demo.skeleton_world[k]), atol=1e-9)
        uv = np.rint(r.intrinsics.project(joints)).astype(int)
        for j in (0, 5, 9, 13, 17):  # wrist and MCPs: inside the palm / forearm, seen from the back of the hand
            u, v = uv[j]
            assert 0 <= u < 320 and 0 <= v < 240, f"joint {j} projects outside the image"
            # the visible skin is in front of the joint by at most the skin thickness along the ray
            gap = joints[j, 2] - z[v, u]
            # (MCPs: the palm's half thickness seen obliquely, 1-2 cm; wrist: inside the forearm, 3-5 cm)
            assert z[v, u] > 0 and -0.003 < gap < (0.06 if j == 0 else 0.025), (k, j, gap)
    # object: in frame 0 the hand is far from it; the sphere's nearest point faces the camera
    z, _ = r.render_metres(demo.intent[0], poses[0])
    c = cam.to_camera(poses[0, :3])
    u, v = np.rint(r.intrinsics.project(c)).astype(int)
    radius = r.scene.object.size[0]
    assert abs(z[v, u] - (np.linalg.norm(c) - radius) * c[2] / np.linalg.norm(c)) < 0.004
    # the object rises with the hand at the end of the demonstration
    assert poses[-1, 2] > poses[0, 2] + 0.1


def test_render_is_uint16_mm_with_invalid_zero(world):
    _, demo, r = world
    depth_mm, joints = r.render(demo.intent[0])
    z, _ = r.render_metres(demo.intent[0])
    assert depth_mm.dtype == np.uint16 and depth_mm.shape == (240, 320) and joints.shape == (21, 3)
    np.testing.assert_array_equal(depth_mm, metres_to_mm(z))
    assert (depth_mm == 0).any(), "the top of the image (beyond the table) must be invalid"
    valid = depth_mm[depth_mm > 0]
    assert valid.min() >= 105 and valid.max() <= 1500


def test_intrinsics_render_exactly_also_off_centre():
    """Tiny spheres at random optical-frame points: their pixel centroids fit fx, fy, cx, cy (and their
    depth is the z-depth, not the ray length)."""
    scene = SceneConfig(object=ObjectConfig(size=[0.003]))
    eye = [0.75, 0.75, 0.5]
    cam = CameraExtrinsics(np.array(eye), look_at_quat(eye, [0.75, 0.75, 0.0]))  # beside the table
    neutral = HandModel("hands/mpl_right.yaml").neutral_actions
    k = Intrinsics(320, 240, 300.0, 260.0, 150.3, 131.7)
    rng = np.random.default_rng(0)
    with DepthRenderer(HumanHandShape(), k, cam, scene, max_range_m=0.9) as r:  # the floor is 1.25 m away
        rows = []
        for _ in range(8):
            pc = np.array([rng.uniform(-0.12, 0.12), rng.uniform(-0.08, 0.08), rng.uniform(0.3, 0.5)])
            z, _ = r.render_metres(neutral, (cam.to_world(pc), [1, 0, 0, 0]))
            v, u = np.nonzero(z > 0)
            assert 0 < len(u) < 400, "only the sphere may be in range"
            rows.append([pc[0] / pc[2], pc[1] / pc[2], u.mean(), v.mean()])
            # z-depth: the sphere's nearest depth is its centre's z minus the radius (a ray length would
            # be longer by 1/cos of the ray angle: up to 3 cm here)
            assert abs(z[z > 0].min() - (pc[2] - 0.003)) < 0.0015
    a = np.array(rows)
    fx, cx = np.polyfit(a[:, 0], a[:, 2], 1)
    fy, cy = np.polyfit(a[:, 1], a[:, 3], 1)
    np.testing.assert_allclose([fx, fy], [300.0, 260.0], atol=1.5)
    np.testing.assert_allclose([cx, cy], [150.3, 131.7], atol=0.3)


def test_set_shape_matches_a_fresh_renderer(world):
    _, demo, _ = world
    other = HumanHandShape.random(np.random.default_rng(5))
    with (
        DepthRenderer(HumanHandShape(), Intrinsics(), CameraExtrinsics()) as r1,
        DepthRenderer(other, Intrinsics(), CameraExtrinsics(), thickness=1.25) as r2,
    ):
        r1.set_shape(other, thickness=1.25)
        z1, j1 = r1.render_metres(demo.intent[30])
        z2, j2 = r2.render_metres(demo.intent[30])
        np.testing.assert_array_equal(z1, z2)
        np.testing.assert_array_equal(j1, j2)
        # a thicker hand covers more pixels
        r1.set_shape(other, thickness=0.9)
        z3, _ = r1.render_metres(demo.intent[30])
        assert ((z3 > 0) & (z3 < 0.5)).sum() < ((z1 > 0) & (z1 < 0.5)).sum()


# --- intrinsics <-> CameraInfo ----------------------------------------------------------------------
def test_intrinsics_camera_info_and_yaml(tmp_path):
    k = Intrinsics(320, 240, 285.0, 280.0, 161.0, 119.0)
    ci = k.to_camera_info_dict()
    assert ci["distortion_model"] == "plumb_bob" and ci["d"] == [0.0] * 5
    assert ci["k"] == [285.0, 0.0, 161.0, 0.0, 280.0, 119.0, 0.0, 0.0, 1.0]
    assert ci["p"] == [285.0, 0.0, 161.0, 0.0, 0.0, 280.0, 119.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    assert (ci["width"], ci["height"]) == (320, 240)
    assert Intrinsics.from_k(320, 240, ci["k"]) == k
    k.to_yaml(tmp_path / "cam.yaml")
    assert Intrinsics.from_yaml(tmp_path / "cam.yaml") == k
    shipped = Intrinsics.from_yaml(find_config("camera_intrinsics.yaml"))
    assert shipped == Intrinsics()
    assert k.scaled(640, 480).scaled(320, 240) == k
    (tmp_path / "dist.yaml").write_text("width: 4\nheight: 3\nk: [1,0,2,0,1,1.5,0,0,1]\nd: [0.1,0,0,0,0]\n")
    with pytest.raises(ValueError, match="distortion"):
        Intrinsics.from_yaml(tmp_path / "dist.yaml")
    uv = k.project(k.backproject(np.full((240, 320), 0.5, np.float32)))
    np.testing.assert_allclose(uv[7, 11], [11, 7], atol=1e-4)


# --- noise model --------------------------------------------------------------------------------------
def _plane(z: float, h: int = 240, w: int = 320) -> np.ndarray:
    return np.full((h, w), z, np.float32)


def test_quantisation_and_noise_grow_with_depth_squared():
    rng = np.random.default_rng(0)
    q = dataclasses.replace(DepthNoise.none(), disparity_step_px=0.125)
    gaps = []
    for z0 in (0.3, 0.8):
        ramp = np.tile(np.linspace(z0 - 0.02, z0 + 0.02, 320, dtype=np.float32), (240, 1))
        levels = np.unique(q.apply(ramp, rng))
        gaps.append(np.median(np.diff(levels)))
    expected = [z * z * 0.125 / (q.focal_px * q.baseline_m) for z in (0.3, 0.8)]
    np.testing.assert_allclose(gaps, expected, rtol=0.1)
    assert gaps[1] / gaps[0] > 6  # (0.8/0.3)² = 7.1
    s = dataclasses.replace(DepthNoise.none(), sigma_disparity_px=0.08)
    stds = [np.std(s.apply(_plane(z), rng) - z) for z in (0.3, 0.8)]
    np.testing.assert_allclose(stds[1] / stds[0], (0.8 / 0.3) ** 2, rtol=0.1)


def test_dropout_fractions_and_where():
    rng = np.random.default_rng(1)
    k = Intrinsics()
    z = _plane(0.7)
    z[80:160, 140:220] = 0.45  # a box in front of a wall
    z[:20] = 0.0  # no geometry: stays invalid
    noise = DepthNoise()
    out = noise.apply(z, rng, k)
    assert out.dtype == np.float32 and (out[:20] == 0).all()
    valid = z > 0
    frac = ((out == 0) & valid).sum() / valid.sum()
    assert 0.01 < frac < 0.12, frac
    # stereo shadow: a band of f·b·(1/z1 - 1/z2) px on the left of the box, nothing on its right
    width = k.fx * noise.baseline_m * (1 / 0.45 - 1 / 0.7)
    clean = dataclasses.replace(DepthNoise.none(), shadow=True)
    sh = clean.apply(z, rng, k)
    band = (sh[100:140, 100:140] == 0).sum(axis=1)
    assert np.all(np.abs(band - width) <= 1.5), (band, width)
    assert (sh[80:160, 220:260] > 0).all()
    # edges: pixels around the box outline are dropped much more often than the flat wall
    e = dataclasses.replace(DepthNoise.none(), edge_prob=1.0).apply(z, rng, k)
    assert (e[120, 137:143] == 0).any() and (e[120, 217:223] == 0).any() and (e[60, 20:300] > 0).all()
    # seeded: the same rng state gives the same frame
    np.testing.assert_array_equal(
        noise.apply(z, np.random.default_rng(3), k), noise.apply(z, np.random.default_rng(3), k)
    )


def test_oblique_surfaces_drop_out():
    rng = np.random.default_rng(2)
    k = Intrinsics()
    obl = dataclasses.replace(DepthNoise.none(), oblique_prob=0.9)
    # a plane through (0, 0, 0.5) tilted by 82° about the image's y axis: z = 0.5 + tan(82°)·x
    t = np.tan(np.radians(82.0))
    a = ((np.arange(320) - k.cx) / k.fx)[None, :]
    z = np.broadcast_to(0.5 / (1 - t * a), (240, 320)).astype(np.float32)
    z = np.where((z > 0.3) & (z < 0.9), z, 0.0).astype(np.float32)
    tilted = ((obl.apply(z, rng, k) == 0) & (z > 0)).sum() / (z > 0).sum()
    flat = (obl.apply(_plane(0.5), rng, k) == 0).mean()
    assert tilted > 0.5 and flat < 0.01, (tilted, flat)


def test_renderer_applies_the_noise(world):
    _, demo, r = world
    clean, _ = r.render(demo.intent[0])
    noisy_r = DepthRenderer(demo.shape, Intrinsics(), CameraExtrinsics(), r.scene, DepthNoise(), seed=4)
    try:
        a, _ = noisy_r.render(demo.intent[0])
        b, _ = noisy_r.render(demo.intent[0], rng=np.random.default_rng(9))
    finally:
        noisy_r.close()
    assert not np.array_equal(a, b)
    lost = ((a == 0) & (clean > 0)).sum() / (clean > 0).sum()
    assert 0.01 < lost < 0.2, lost
    both = (a > 0) & (clean > 0)
    assert np.median(np.abs(a[both].astype(int) - clean[both])) <= 3
    assert CAMERA_NAME == "depth_optical"
