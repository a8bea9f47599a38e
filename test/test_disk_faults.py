"""Disk faults while recording (issue 14): a full file system (ENOSPC) and a read-only remount (EROFS) of a
small tmpfs, under the core's EpisodeRecorder and under recorder_node in a real process. The bag open at the
fault is cut short (readable up to the fault through bags.read, completed by `bag recover`), one error is
reported, the recorder keeps running and records again once the disk takes writes.

The tmpfs needs root (mount); without it the tests are skipped."""

from __future__ import annotations

import errno
import json
import signal
import subprocess
import time
import warnings
from pathlib import Path

import pytest

from hand_retarget_ros.bags.crash_safe_writer import DiskFault, EpisodeWriter, RecordingError
from hand_retarget_ros.bags.read import describe_bag
from hand_retarget_ros.bags.recovery import recover_bag
from hand_retarget_ros.episodes.recorder import EpisodeRecorder, RecorderConfig
from test_recorder import PS, pose_cdr, read_with_rosbags


def _mount(args: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(args, capture_output=True, text=True, timeout=10)


@pytest.fixture
def disk(tmp_path: Path):
    """A 2 MiB tmpfs (unmounted afterwards)."""
    d = tmp_path / "disk"
    d.mkdir()
    r = _mount(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(d)])
    if r.returncode:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    yield d
    _mount(["umount", "-l", str(d)])


def fill(disk: Path) -> Path:
    """Fill the file system up (ENOSPC); the filler file."""
    filler = disk / "filler"
    with filler.open("wb") as f:
        try:
            while True:
                f.write(b"\0" * 65536)
                f.flush()
        except OSError as e:
            assert e.errno == errno.ENOSPC
    return filler


def remount(disk: Path, mode: str) -> None:
    r = _mount(["mount", "-o", f"remount,{mode}", str(disk)])
    assert r.returncode == 0, r.stderr


def read_count(bag: Path, topic: str) -> int:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # an unfinished bag reads with a warning
        return describe_bag(bag).counts.get(topic, 0)


def test_writer_fault_names_the_errno_and_leaves_the_bag_recoverable(disk: Path) -> None:
    w = EpisodeWriter(disk / "ep", flush_interval_s=0.0)
    w.add_topic("/object/pose", PS)
    for i in range(20):
        w.write("/object/pose", pose_cdr(i, i), i + 1)
    w.flush()
    fill(disk)
    with pytest.raises(DiskFault) as exc:
        for i in range(20, 10_000):
            w.write("/object/pose", pose_cdr(i, i), i + 1)
    assert exc.value.code == "ENOSPC" and "No space left" in exc.value.reason and isinstance(exc.value, RecordingError)
    with pytest.raises(DiskFault):  # unusable from now on
        w.write("/object/pose", pose_cdr(0, 0), 1)
    w.abort()  # closes without raising
    assert read_count(disk / "ep", "/object/pose") >= 20
    (disk / "filler").unlink()
    rep = recover_bag(disk / "ep")
    assert rep.recovered and rep.counts["/object/pose"] >= 20
    assert len(read_with_rosbags(disk / "ep")["/object/pose"]) == rep.counts["/object/pose"]
    # a bag that cannot even be created: nothing is left behind
    remount(disk, "ro")
    with pytest.raises(DiskFault, match="EROFS"):
        EpisodeWriter(disk / "ro_ep")
    remount(disk, "rw")
    assert not (disk / "ro_ep").exists()


def test_episode_recorder_cuts_short_reports_once_and_records_again(disk: Path) -> None:
    logs: list[str] = []
    errors: list[str] = []
    rec = EpisodeRecorder(
        RecorderConfig(output_dir=disk / "bags", flush_interval_s=0.0, activity_topics=("/object/pose",)),
        describe=dict,
        log=logs.append,
        error=errors.append,
    )
    rec.start()
    first = rec.writer.path

    def feed(n: int, start: int) -> None:
        for i in range(start, start + n):
            rec.record("/object/pose", PS, pose_cdr(i, i), 10 + i, 10 + i, lambda: [], {"/object/pose"})
            rec.flush_tick({"/object/pose"})

    feed(50, 0)
    filler = fill(disk)
    feed(2000, 50)  # never raises
    assert rec.fault is not None and rec.fault.code == "ENOSPC" and rec.writer is None
    assert rec.cut_bags == [first] and len(errors) == 1, errors
    assert "ENOSPC" in errors[0] and "cut short" in errors[0] and "bag recover" in errors[0]
    assert read_count(first, "/object/pose") >= 50
    with pytest.raises(RecordingError, match="ENOSPC"):
        rec.start()
    assert not rec.retry() and len(errors) == 1  # still full: quiet
    filler.unlink()
    assert rec.retry() and rec.fault is None and rec.writer is not None
    assert any("takes writes again" in m for m in logs)
    feed(10, 3000)
    second = rec.writer.path
    filler = fill(disk)  # a new fault: reported again
    feed(2000, 3100)
    assert rec.cut_bags == [first, second] and len(errors) == 2
    path, meta = rec.stop()  # paused by the fault: the stop names the bag cut short, the retries end
    assert meta["cut_short"] and "ENOSPC" in meta["fault"] and path == second
    filler.unlink()
    assert not rec.retry()
    rec.start()
    feed(10, 6000)
    path, meta = rec.stop()
    assert meta["cut_short"] is False and (path / "metadata.yaml").exists()
    # read-only (tmpfs refuses a read-only remount while a file is open for writing: between bags here)
    remount(disk, "ro")
    with pytest.raises(RecordingError, match="EROFS"):
        rec.start()
    assert len(errors) == 3 and "EROFS" in errors[2]
    remount(disk, "rw")
    assert rec.on_episode(3, time.time_ns()) and rec.writer is not None  # the next episode retries
    feed(10, 7000)
    path, meta = rec.stop()
    assert meta["cut_short"] is False and path.name.endswith("_ep003")
    for bag in rec.cut_bags:
        assert read_count(bag, "/object/pose") > 0
        recover_bag(bag)
        assert (bag / "metadata.yaml").exists() and read_with_rosbags(bag)["/object/pose"]


# --------------------------------------------------------------------------------------------
# recorder_node in a real process
# --------------------------------------------------------------------------------------------

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import PoseStamped  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from ros_helpers import GraphProbe, ros_env, wait_until  # noqa: E402
from test_recorder import publish_pose, start_recorder  # noqa: E402


def recorder_status(diag) -> dict[str, str] | None:
    """The latest recorder_node status: its values plus 'level' and 'message'."""
    for msg in reversed(diag.msgs):
        for st in msg.status:
            if st.name == "recorder_node":
                return {**{kv.key: kv.value for kv in st.values}, "level": st.level, "message": st.message}
    return None


def test_recorder_node_survives_a_full_disk(tmp_path: Path, disk: Path) -> None:
    env = ros_env()
    with GraphProbe(env) as probe:
        pose = probe.publisher("/object/pose", PoseStamped)
        diag = probe.collect("/diagnostics", DiagnosticArray, 50)
        rec = start_recorder(
            tmp_path,
            env,
            output_dir=str(disk / "bags"),
            topics=["/object/pose"],
            activity_topics=["/object/pose"],
            fault_retry_s=0.5,
            record_tf=False,
            record_scene=False,
            parameter_nodes=[""],
        )
        seq = [0]

        def tick() -> None:
            publish_pose(pose, seq[0], 0.035)
            seq[0] += 1

        try:
            wait_until(lambda: pose.get_subscription_count() or not rec.alive, 20, "the recorder to subscribe")
            timer = probe.timer(0.01, tick)
            wait_until(lambda: (recorder_status(diag) or {}).get("recording") == "true", 20, "recording")
            s0 = seq[0]  # a count of poses sent, not a duration: the bag holds >= 50 of them on a machine of any speed
            wait_until(lambda: seq[0] - s0 >= 100, 60, "100 poses sent while recording")
            filler = fill(disk)
            st = wait_until(
                lambda: (s := recorder_status(diag)) and s.get("disk_fault") and s, 20, "the fault in /diagnostics"
            )
            assert st["level"] == DiagnosticStatus.ERROR and st["disk_fault"].startswith("ENOSPC"), st
            assert st["recording"] == "false" and st["cut_short"] == "1" and "cut short" in st["message"]
            cut = Path(st["last_cut_short"])
            r = probe.call(Trigger, "/recorder/start", Trigger.Request())
            assert not r.success and "ENOSPC" in r.message, r.message
            time.sleep(1.5)  # retries on a full disk stay quiet
            assert rec.alive, rec.tail()
            assert rec.output().count("disk fault ENOSPC") == 1, rec.tail()
            filler.unlink()
            wait_until(
                lambda: (s := recorder_status(diag)) and s["recording"] == "true" and not s["disk_fault"],
                20,
                "recording again once space returns",
            )
            s0 = seq[0]
            wait_until(lambda: seq[0] - s0 >= 100, 60, "100 poses sent while recording again")
            fill(disk)
            wait_until(lambda: (recorder_status(diag) or {}).get("cut_short") == "2", 20, "the second fault")
            r = probe.call(Trigger, "/recorder/stop", Trigger.Request())
            answer = json.loads(r.message)
            assert r.success and answer["cut_short"] and "ENOSPC" in answer["fault"], r.message
            assert "bag recover" in answer["note"]
            (disk / "filler").unlink()
            timer.cancel()
            rec.kill(signal.SIGINT)
            assert rec.wait(15) == 0, rec.tail()
        finally:
            rec.stop()
    text = rec.output()
    assert "Traceback" not in text and text.count("disk fault ENOSPC") == 2, text
    bags = sorted((disk / "bags").iterdir())
    assert len(bags) == 2 and bags[0] == cut, bags
    for bag in bags:  # both cut short: readable up to the fault, then recovered
        assert not (bag / "metadata.yaml").exists()
        n = read_count(bag, "/object/pose")
        assert n >= 50, (bag, n)
        rep = recover_bag(bag)
        assert rep.counts["/object/pose"] == n and len(read_with_rosbags(bag)["/object/pose"]) == n
