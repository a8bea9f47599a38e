"""Skeleton noise models (docs/noise_models.md): the pinned `hpe` stream, reproducibility, what each model does
to a skeleton, the spec parser and the CLI's --noise validation."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from hand_pose_estimator.noise import Compose, FingerDrift, FrameDrops, HandOffset, HPENoise, Occlusion, ShortTips
from hand_pose_estimator.noise_registry import NOISE_MODELS, NOISE_NAMES, make_noise
from hand_retarget_ros.cli import build_parser
from hand_retarget_ros.launcher import Teleop, TeleopError, TeleopOptions
from hand_retarget_ros.model.skeleton import FINGER_JOINTS, PARENT

RATE = 30.0


def rot_x(v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """(T, 3) ``v`` rotated by (T,) ``a`` rad about +x."""
    c, s = np.cos(a), np.sin(a)
    return np.stack([v[..., 0], c * v[..., 1] - s * v[..., 2], s * v[..., 1] + c * v[..., 2]], -1)


def hand_sequence(seconds: float = 10.0, moving_palm: bool = True) -> np.ndarray:
    """(T, 21, 3) camera-frame right hand 0.5 m away: palm in the x-y plane, fingers flexing about x out of
    phase, the whole hand translating (unless ``moving_palm`` is False)."""
    t = np.arange(int(seconds * RATE)) / RATE
    roots = np.array([[0.03, 0.03, 0], [0.02, 0.09, 0], [0, 0.095, 0], [-0.02, 0.09, 0], [-0.04, 0.08, 0]])
    lengths = np.array(
        [[0.04, 0.03, 0.025], [0.045, 0.025, 0.02], [0.05, 0.03, 0.022], [0.045, 0.028, 0.02], [0.035, 0.02, 0.018]]
    )
    skel = np.zeros((len(t), 21, 3))
    for f, joints in enumerate(FINGER_JOINTS):
        skel[:, joints[0]] = roots[f]
        theta = 0.35 + 0.3 * np.sin(2 * np.pi * 0.4 * t + f)  # rad per joint
        for k in range(3):
            d = rot_x(np.tile([0.0, 1.0, 0.0], (len(t), 1)), -(k + 1) * theta)
            skel[:, joints[k + 1]] = skel[:, joints[k]] + lengths[f, k] * d
    if moving_palm:
        skel[:, :, 0] += 0.05 * np.sin(2 * np.pi * 0.2 * t)[:, None]
    return skel + np.array([0, 0, 0.5])


def bones(skel: np.ndarray) -> np.ndarray:
    return np.linalg.norm(skel[:, 1:] - skel[:, PARENT[1:]], axis=-1)


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(int), 0]))
    return list(zip(edges[::2], edges[1::2]))


def test_hpe_stream_is_unchanged() -> None:
    """HPENoise draws exactly what it drew before the other models were added (checksums taken then)."""
    x = np.random.default_rng(123).normal(0, 0.05, (200, 21, 3)) + np.array([0, 0, 0.5])
    y, d = HPENoise().apply(x, 30.0, np.random.default_rng(7))
    assert hashlib.sha256(np.ascontiguousarray(y).tobytes()).hexdigest() == (
        "fa60e40f1831a375e6ad8b2f5aed74e050f742a8d44ec6a6c37721d07779bcb2"
    )
    assert hashlib.sha256(d.tobytes()).hexdigest() == "5ac931e247538a2357eca2497046011ca3b265f8889b4c77892c27f80f188d8f"
    assert isinstance(make_noise("hpe"), HPENoise) and make_noise("hpe") == HPENoise()


@pytest.mark.parametrize("name", list(NOISE_MODELS))
def test_every_model_is_seeded(name: str) -> None:
    x = hand_sequence()
    model = make_noise(name)
    a, da = model.apply(x, RATE, np.random.default_rng(5))
    b, db = model.apply(x, RATE, np.random.default_rng(5))
    c, _ = model.apply(x, RATE, np.random.default_rng(6))
    assert np.array_equal(a, b) and np.array_equal(da, db)
    assert not np.allclose(a, c)
    assert a.shape == x.shape and da.shape == (len(x),) and da.dtype == bool and np.isfinite(a).all()


def test_finger_drift_rotates_fingers_rigidly() -> None:
    x = hand_sequence()
    y, _ = FingerDrift(jitter=0.0).apply(x, RATE, np.random.default_rng(0))
    np.testing.assert_allclose(bones(y), bones(x), atol=1e-9)  # rotations about the MCPs keep every bone
    np.testing.assert_array_equal(y[:, [0, 1, 5, 9, 13, 17]], x[:, [0, 1, 5, 9, 13, 17]])  # roots stay
    tip_err = np.linalg.norm(y[:, FINGER_JOINTS[:, -1]] - x[:, FINGER_JOINTS[:, -1]], axis=-1)
    assert tip_err.mean() > 0.01  # ~12 deg on a ~10 cm finger: centimetres at the tip
    z, _ = FingerDrift().apply(x, RATE, np.random.default_rng(0))
    assert np.median(np.abs(bones(z) - bones(x))) < 2 * 0.002  # with jitter: bone lengths within the jitter


def test_short_tips_shortens_the_distal_bones() -> None:
    x = hand_sequence()
    y, _ = ShortTips(jitter=0.0).apply(x, RATE, np.random.default_rng(0))
    ratio = bones(y) / bones(x)
    tip_bones, dip_bones = FINGER_JOINTS[:, 3] - 1, FINGER_JOINTS[:, 2] - 1
    assert (ratio[:, tip_bones] >= 0.6 - 1e-9).all() and (ratio[:, tip_bones] <= 0.8 + 1e-9).all()
    assert (ratio[:, dip_bones] >= 1 - 0.4 * 0.4 - 1e-9).all() and (ratio[:, dip_bones] <= 1 - 0.2 * 0.4 + 1e-9).all()
    np.testing.assert_allclose(np.delete(ratio, np.r_[tip_bones, dip_bones], axis=1), 1.0)
    assert ratio[:, tip_bones].std(0).min() > 0.01  # the factor varies over time
    z, _ = ShortTips().apply(x, RATE, np.random.default_rng(0))
    assert (bones(z)[:, tip_bones].mean(0) / bones(x)[:, tip_bones].mean(0) < 0.85).all()  # with jitter: on average


def test_short_tips_open_mode_straightens_the_fingers() -> None:
    x = hand_sequence()
    y, _ = ShortTips(mode="open", jitter=0.0).apply(x, RATE, np.random.default_rng(0))
    np.testing.assert_allclose(bones(y), bones(x), atol=1e-9)

    def dip_angle(s: np.ndarray) -> np.ndarray:
        a = s[:, FINGER_JOINTS[:, 2]] - s[:, FINGER_JOINTS[:, 1]]
        b = s[:, FINGER_JOINTS[:, 3]] - s[:, FINGER_JOINTS[:, 2]]
        return np.arccos(np.sum(a * b, -1) / np.linalg.norm(a, axis=-1) / np.linalg.norm(b, axis=-1))

    r = dip_angle(y) / dip_angle(x)
    assert (r >= 0.6 - 1e-6).all() and (r <= 0.8 + 1e-6).all()
    with pytest.raises(ValueError, match="mode"):
        ShortTips(mode="sideways")


def test_occlusion_holds_some_fingers_while_others_move() -> None:
    x = hand_sequence(moving_palm=False)
    y, _ = Occlusion(rate=1.0, jitter=0.0).apply(x, RATE, np.random.default_rng(1))
    still = np.ptp(np.lib.stride_tricks.sliding_window_view(y, 9, axis=0), axis=-1).max(-1)  # (T-8, 21)
    moved = np.ptp(np.lib.stride_tricks.sliding_window_view(x, 9, axis=0), axis=-1).max(-1)
    held = (still < 1e-12) & (moved > 1e-3)  # constant for 0.3 s although the finger moved
    assert held.any()
    t, j = np.argwhere(held)[0]
    finger = next(f for f, joints in enumerate(FINGER_JOINTS) if j in joints)
    others = np.delete(FINGER_JOINTS[:, 1:], finger, axis=0).ravel()
    assert (still[t, others] > 1e-3).any()  # meanwhile other fingers move
    assert not held[:, FINGER_JOINTS[:, 0]].any()  # the palm stays tracked


def test_occlusion_holds_relative_to_the_palm_and_can_guess_open() -> None:
    x = hand_sequence(moving_palm=True)
    y, _ = Occlusion(rate=1.0, jitter=0.0).apply(x, RATE, np.random.default_rng(1))
    np.testing.assert_allclose(y[:, FINGER_JOINTS[:, 0]], x[:, FINGER_JOINTS[:, 0]])
    np.testing.assert_allclose(bones(y), bones(x), atol=1e-9)  # the held finger rides with the palm
    z, _ = Occlusion(rate=1.0, jitter=0.0, open_guess=1.0).apply(x, RATE, np.random.default_rng(1))
    changed = np.linalg.norm(z - x, axis=-1).max(-1) > 1e-9
    assert changed.any()
    index = z[:, FINGER_JOINTS[1]] - z[:, [0]]
    straight = np.linalg.norm(np.cross(index[:, 3], index[:, 0]), axis=-1) < 1e-9  # tip on the wrist-MCP line
    assert straight.any() and not np.linalg.norm(np.cross(x[:, 8] - x[:, 0], x[:, 5] - x[:, 0]), axis=-1).min() < 1e-6


def test_hand_offset_is_two_to_three_centimetres() -> None:
    x = hand_sequence()
    y, _ = HandOffset(jitter=0.0).apply(x, RATE, np.random.default_rng(0))
    off = y - x
    np.testing.assert_allclose(off, off[:, :1].repeat(21, 1), atol=1e-12)  # one rigid offset per frame
    norm = np.linalg.norm(off[:, 0], axis=-1)
    assert norm.min() >= 0.02 - 1e-12 and norm.max() <= 0.03 + 1e-12
    assert np.ptp(norm) > 1e-3  # a new magnitude per episode
    z, _ = HandOffset().apply(x, RATE, np.random.default_rng(0))
    mean_norm = np.linalg.norm((z - x).mean(1), axis=-1)
    assert mean_norm.min() > 0.02 - 0.002 and mean_norm.max() < 0.03 + 0.002


def test_frame_drops_come_in_bursts() -> None:
    x = hand_sequence(30.0)
    y, d = FrameDrops(drop_prob=0.0).apply(x, RATE, np.random.default_rng(0))
    r = [e - s for s, e in runs(d)]
    assert len(r) >= 3 and max(r) >= 3  # several bursts, some many frames long
    assert max(r) <= 2 * 0.5 * RATE + 1  # at most two overlapping bursts of 0.5 s
    assert 0.01 < d.mean() < 0.3
    assert np.abs(y - x).max() < 0.02  # the kept frames carry the jitter only


def test_compose_applies_in_sequence() -> None:
    m = make_noise("frame-drops:jitter=0+hand-offset:jitter=0")
    assert isinstance(m, Compose) and [type(k) for k in m.models] == [FrameDrops, HandOffset]
    x = hand_sequence()
    y, d = m.apply(x, RATE, np.random.default_rng(3))
    assert d.any() and np.linalg.norm(y - x, axis=-1).min() >= 0.02 - 1e-12


def test_make_noise_parses_specs() -> None:
    assert make_noise("none") is None and NOISE_NAMES[0] == "none"
    assert set(NOISE_NAMES) == {"none", "hpe", "finger-drift", "short-tips", "occlusion", "hand-offset", "frame-drops"}
    assert make_noise("hand-offset:magnitude=0.025") == HandOffset(magnitude=0.025)
    assert make_noise("hand-offset:magnitude=0.02, tau=3") == HandOffset(magnitude=0.02, tau=3.0)
    m = make_noise("occlusion:max_fingers=3,open_guess=0.5")
    assert m == Occlusion(max_fingers=3, open_guess=0.5) and isinstance(m.max_fingers, int)
    assert make_noise("short-tips:mode=open,scale_min=0.5") == ShortTips(mode="open", scale_min=0.5)
    assert make_noise("hpe:outlier_frames=2/6").outlier_frames == (2, 6)
    assert make_noise("finger-drift:flexion_deg=15") == FingerDrift(flexion_deg=15.0)


@pytest.mark.parametrize(
    "spec, words",
    [
        ("bogus", ["unknown noise model 'bogus'", *NOISE_NAMES]),
        ("hand-offset:size=0.02", ["'hand-offset'", "unknown key 'size'", "magnitude", "magnitude_spread"]),
        ("hand-offset:magnitude=big", ["'hand-offset'", "'big'", "magnitude", "float"]),
        ("occlusion:max_fingers=1.5", ["'occlusion'", "max_fingers", "int"]),
        ("frame-drops:burst_rate", ["'frame-drops'", "not key=value", "burst_rate"]),
        ("none:jitter=1", ["'none'"]),
        ("short-tips:mode=sideways", ["mode", "sideways"]),
    ],
)
def test_make_noise_rejects_bad_specs(spec: str, words: list[str]) -> None:
    with pytest.raises(ValueError) as e:
        make_noise(spec)
    assert all(w in str(e.value) for w in words), str(e.value)


def test_cli_noise_is_validated_by_argparse(capsys) -> None:
    with pytest.raises(SystemExit) as e:
        build_parser().parse_args(["synth", "x.mcap", "--noise", "bogus"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "argument --noise" in err and all(n in err for n in NOISE_NAMES) and "depth-hpe" in err, err
    assert build_parser().parse_args(["synth", "x.mcap", "--noise", "depth-hpe"]).noise == "depth-hpe"
    a = build_parser().parse_args(["synth", "x.mcap", "--noise", "hand-offset:magnitude=0.025"])
    assert a.noise == "hand-offset:magnitude=0.025"
    assert build_parser().parse_args(["teleop", "--noise", "occlusion"]).noise == "occlusion"
    with pytest.raises(SystemExit) as e:
        build_parser().parse_args(["teleop", "--noise", "depth-hpe"])
    assert e.value.code == 2


def test_the_launcher_refuses_a_bad_noise_spec_before_starting() -> None:
    with pytest.raises(TeleopError, match="--noise: unknown noise model 'bogus'"):
        Teleop(TeleopOptions(source="skeleton", noise="bogus"))
