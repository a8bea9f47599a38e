"""hand_retarget_ros.episodes.recorder: the recorder's episode state machine, in-process (no rclpy)."""

from __future__ import annotations

from pathlib import Path

from hand_retarget_ros.bags.read import read_topic_arrays
from hand_retarget_ros.episodes.metadata import read_episode_metadata
from hand_retarget_ros.episodes.recorder import EpisodeRecorder, RecorderConfig
from test_recorder import PS, pose_cdr

SKEL = "/hand_pose/skeleton"
OBJ = "/object/pose"
T0 = 1_700_000_000_000_000_000


def make(tmp_path: Path, **cfg) -> tuple[EpisodeRecorder, list[str], list[float]]:
    logs: list[str] = []
    now = [0.0]
    rec = EpisodeRecorder(
        RecorderConfig(output_dir=tmp_path, activity_topics=(OBJ,), **cfg),
        describe=lambda: {"object": "sphere"},
        log=logs.append,
        clock=lambda: now[0],
    )
    return rec, logs, now


def put(rec: EpisodeRecorder, i: int, log_ns: int, subscribed=(OBJ,)) -> None:
    rec.record(OBJ, PS, pose_cdr(i, log_ns), log_ns, log_ns, lambda: [], subscribed)


def test_split_routes_late_messages_to_the_old_bag_and_closes_it_when_caught_up(tmp_path: Path) -> None:
    rec, logs, now = make(tmp_path)
    rec.on_episode(3, T0)  # before start: only remembered
    first = rec.start(T0)
    assert first.name.endswith("_ep003") and rec.bag_episode == 3
    put(rec, 0, T0 + 1)
    assert rec.on_episode(4, T0 + 100)  # a change: new bag, the old one waits for its queued messages
    assert rec.bag_episode == 4 and len(rec.closing) == 1 and rec.bags == []
    put(rec, 1, T0 + 50)  # received before the change: still episode 3
    assert len(rec.closing) == 1
    put(rec, 2, T0 + 150)  # after the change: the queue has caught up, the old bag closes
    assert rec.closing == [] and rec.bags == [first]
    old = [m.pose.position.x for _, m in read_topic_arrays(first, OBJ)]
    assert old == [0.0, 1.0]
    meta = read_episode_metadata(first)
    assert [m["phase"] for m in meta] == ["start", "stop"] and meta[-1]["object"] == "sphere"
    assert meta[-1]["stop_reason"] == "episode 3 -> 4"
    path, stop = rec.stop()
    assert [m.pose.position.x for _, m in read_topic_arrays(path, OBJ)] == [2.0]
    assert stop["counts"][OBJ] == 1 and rec.bags == [first, path] and rec.writer is None


def test_grace_period_and_idle_discard(tmp_path: Path) -> None:
    rec, logs, now = make(tmp_path, split_grace_s=1.0)
    rec.start(T0)
    rec.on_episode(1, T0)  # first value: names the bag, no split
    assert rec.closing == [] and rec.bag_episode == 1
    rec.on_episode(2, T0 + 10)  # nothing recorded in episode 1: it is idle
    rec.flush_tick({OBJ})
    assert len(rec.closing) == 1  # within the grace period
    now[0] = 1.5
    rec.flush_tick({OBJ})
    assert rec.closing == [] and rec.bags == []  # closed after the grace period, and discarded as idle
    assert any(line.startswith("discarded") for line in logs)
    rec.shutdown()
    assert rec.writer is None and not any(tmp_path.iterdir())  # the idle second episode went too
