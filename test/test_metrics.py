"""Tests of hand_retarget_ros.episodes.metrics (paper §6.2): lifting frames, sequence of interest, lifting
ratio and success, on hand-built trajectories."""

from __future__ import annotations

import numpy as np
import pytest

from hand_retarget_ros.episodes.metrics import MetricsConfig, episode_metrics

REST = 0.035  # resting height of the sphere's centre
FAR = 0.1  # contact distance of a point nowhere near the object
TOUCH = 0.005  # < MetricsConfig.touch (1 cm)


def trajectory(t: int = 10):
    """(object_z, contact): object at rest, no point near it."""
    return np.full(t, REST), np.full((t, 6), FAR)


def test_grasp_and_lift():
    z, c = trajectory(10)
    c[3:, 1:3] = TOUCH  # thumb + index touch from frame 3: sequence of interest starts, 7 frames
    c[:, 0] = 0.05  # palm 5 cm from the object (< 0.2 m)
    z[6:] = REST + 0.05  # lifted 5 cm from frame 6: lifting frames 6..9 = 4
    m = episode_metrics(z, REST, c)
    assert m["frames"] == 10
    assert m["interest_start"] == 3
    assert m["interest_frames"] == 7
    assert m["lifting_frames"] == 4
    assert m["lifting_ratio"] == pytest.approx(4 / 7)
    assert m["success"] is True  # held in the air at the last frame
    assert m["max_lift"] == pytest.approx(0.05)


def test_lifted_high_then_dropped_is_success():
    z, c = trajectory(12)
    c[2:8, 1:4] = TOUCH  # three tips from frame 2 to 7, then let go
    z[4:8] = REST + np.array([0.06, 0.12, 0.18, 0.18])  # > 17 cm at frames 6, 7
    m = episode_metrics(z, REST, c)
    # lifting frames: 4..7 (above, touching, palm FAR = 0.1 < 0.2); interest: frames 2..11 = 10
    assert m["interest_start"] == 2 and m["interest_frames"] == 10
    assert m["lifting_frames"] == 4
    assert m["lifting_ratio"] == pytest.approx(0.4)
    assert m["success"] is True
    assert m["max_lift"] == pytest.approx(0.18)


def test_lifted_then_dropped_below_success_height_fails():
    z, c = trajectory(12)
    c[2:8, 1:4] = TOUCH
    z[4:8] = REST + 0.10  # 10 cm, then back on the table with nothing touching
    m = episode_metrics(z, REST, c)
    assert m["lifting_frames"] == 4
    assert m["success"] is False


def test_never_touched():
    z, c = trajectory(20)
    m = episode_metrics(z, REST, c)
    assert m["interest_frames"] == 0
    assert m["interest_start"] is None
    assert m["lifting_frames"] == 0
    assert m["lifting_ratio"] == 0.0
    assert m["success"] is False
    assert m["max_lift"] == 0.0


def test_lift_without_contact_is_not_lifting():
    # object above the table and two tips close, but the palm 30 cm away: not a lifting frame
    z, c = trajectory(8)
    c[1:, 1:3] = TOUCH  # interest from frame 1 (7 frames)
    c[:, 0] = 0.3  # palm farther than 0.2 m: no lifting frame
    z[4:] = REST + 0.05
    m = episode_metrics(z, REST, c)
    assert m["interest_frames"] == 7
    assert m["lifting_frames"] == 0
    assert m["lifting_ratio"] == 0.0
    assert m["success"] is False


def test_lifting_before_interest_is_not_counted():
    z, c = trajectory(10)
    c[2:, 1] = TOUCH  # one point only from frame 2: close, but not a sequence of interest yet
    c[6:, 2] = TOUCH  # the second point from frame 6: interest 6..9 = 4 frames
    z[3:] = REST + 0.03  # above the table from frame 3: lifting frames 3..9, of which 6..9 count
    m = episode_metrics(z, REST, c)
    assert m["interest_start"] == 6 and m["interest_frames"] == 4
    assert m["lifting_frames"] == 4
    assert m["lifting_ratio"] == 1.0
    assert m["success"] is True


def test_one_point_touching_is_close_enough_for_lifting():
    # once the sequence of interest started, a lifting frame needs >= 1 point close, not 2
    z, c = trajectory(6)
    c[0:2, 1:3] = TOUCH  # interest from frame 0
    c[2:, 1] = TOUCH  # only the thumb from frame 2
    z[3:] = REST + 0.02
    m = episode_metrics(z, REST, c)
    assert m["interest_frames"] == 6
    assert m["lifting_frames"] == 3
    assert m["lifting_ratio"] == pytest.approx(0.5)


def test_config_thresholds_and_empty():
    z, c = trajectory(5)
    c[:, 1:3] = 0.015  # 1.5 cm: not touching at the default 1 cm ...
    z[:] = REST + 0.02
    assert episode_metrics(z, REST, c)["interest_frames"] == 0
    m = episode_metrics(z, REST, c, MetricsConfig(touch=0.02))  # ... touching at 2 cm
    assert m["interest_frames"] == 5 and m["lifting_frames"] == 5
    assert episode_metrics(z, REST, c)["success"] is False  # 2 cm, untouched
    assert episode_metrics(z, REST, c, MetricsConfig(success_height=0.015))["success"] is True  # height alone
    empty = episode_metrics(np.zeros(0), REST, np.zeros((0, 6)))
    assert empty["frames"] == 0 and empty["lifting_ratio"] == 0.0 and empty["success"] is False
