"""Fault injection in the live graph (issue 14): the closed loop camera_node (synthetic, looping) -> hpe_node ->
retarget_node -> sim_node, with recorder_node, in real processes started by the launcher's process management
(:class:`hand_retarget_ros.launcher.processes.Processes`). Each node in turn gets SIGKILL and is restarted; the
rest must stay up, the sim's watchdog must relax the hand while no actions come, the actions must come back, and
the recording must be intact -- every bag complete, except those the killed recorder had open, which `bag recover`
completes, losing no more than the recorder's flush interval and its own queueing lag (measured in this run) --
no count or duration that depends on how fast the nodes restart."""

from __future__ import annotations

import signal
import time
import warnings
from pathlib import Path

import pytest
import yaml

pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from hand_retarget_ros.bags.crash_safe_writer import RecordingError  # noqa: E402
from hand_retarget_ros.bags.read import describe_bag  # noqa: E402
from hand_retarget_ros.bags.recovery import recover_bag  # noqa: E402
from hand_retarget_ros.launcher import GRAPH  # noqa: E402
from hand_retarget_ros.launcher.processes import Processes  # noqa: E402
from ros_helpers import CONFIG, GraphProbe, ros_env, wait_until  # noqa: E402

ORDER = ("camera_node", "hpe_node", "retarget_node", "sim_node", "recorder_node")
START = ("sim_node", "recorder_node", "retarget_node", "hpe_node", "camera_node")


def diag_value(diag, node: str, key: str, since: float) -> str | None:
    """The latest ``key`` of ``node``'s /diagnostics received after ``since``."""
    for msg in reversed(diag.since(since)):
        for st in msg.status:
            if st.name == node:
                return {kv.key: kv.value for kv in st.values}.get(key)
    return None


def kill_and_restart(procs: Processes, name: str, actions, diag, report: list[str]) -> tuple[int, float]:
    """SIGKILL ``name``, check the rest stays up (and the watchdog relaxes the hand when the actions stop),
    restart it, wait until the actions flow again; the wall time (ns) and the monotonic time of the kill. The
    waits are give-up limits (generous: a loaded machine restarts hpe_node in 10+ s), not speeds."""
    t_kill, kill_ns = time.monotonic(), time.time_ns()
    procs.children[name].proc.send_signal(signal.SIGKILL)
    procs.children[name].proc.wait(5)
    if name in ("camera_node", "hpe_node", "retarget_node"):  # no actions any more: the watchdog relaxes the hand
        # "idle" when the synthetic source's loop resets the scene within the watchdog's 0.5 s: a reset puts the
        # hand at its neutral start and disarms the watchdog until the next command (seen in a full run: the last
        # action 0.1 s before a reset, no "relaxed" in the next 10 s)
        wait_until(
            lambda: diag_value(diag, "sim_node", "watchdog", t_kill) in ("relaxed", "idle"),
            30,
            f"the sim's watchdog to relax the hand (or a scene reset to idle it) after killing {name}",
        )
    else:
        time.sleep(1.0)
    down = [n for n in START if n != name and procs.children[n].proc.poll() is not None]
    assert not down, f"{down} went down with {name}: " + procs.children[down[0]].tail()
    procs.restart(name)
    t_restart = time.monotonic()
    if name == "recorder_node":
        wait_until(
            lambda: diag_value(diag, "recorder_node", "recording", t_restart) == "true",
            90,
            "the restarted recorder to record",
        )
    wait_until(
        lambda: (
            len(actions.since(t_restart)) > 30
            and (name != "sim_node" or diag_value(diag, "sim_node", "watchdog", t_restart) == "ok")
        ),
        120,
        f"actions flowing again after restarting {name}",
    )
    report.append(f"{name} back after {time.monotonic() - t_kill:.1f} s")
    return kill_ns, t_kill


def recorder_lag_s(diag, t0: float, t1: float) -> float:
    """The recorder's own queueing lag (DDS receipt -> its callback), the largest its /diagnostics reported for
    the windows received in [t0, t1]: how far behind a loaded machine's recorder ran (s)."""
    lags = [
        float(kv.value)
        for t, msg in diag.received()
        if t0 <= t <= t1
        for st in msg.status
        if st.name == "recorder_node"
        for kv in st.values
        if kv.key == "max_lag_ms"
    ]
    return max(lags, default=0.0) * 1e-3


def test_kill_and_restart_every_node_in_turn(tmp_path: Path) -> None:
    env = ros_env()
    bags = tmp_path / "bags"
    params = {
        "camera_node": {"loop": True, "start_delay_s": 0.5, "seed": 0},
        "recorder_node": {"output_dir": str(bags), "topics": list(GRAPH.recorded_topics("synthetic"))},
    }
    procs = Processes(CONFIG, env, tmp_path)
    t_test = time.monotonic()
    report: list[str] = []
    with GraphProbe(env) as probe:
        actions = probe.collect("/hand_model/actions", JointState, 100)
        diag = probe.collect("/diagnostics", DiagnosticArray, 50)
        try:
            for name in START:
                procs.start(GRAPH[name], params.get(name, {}))
            wait_until(lambda: len(actions) > 30 or procs.failed(), 180, "actions from the closed loop")
            assert procs.failed() is None, procs.failed().tail()
            kills = {name: kill_and_restart(procs, name, actions, diag, report) for name in ORDER}
            time.sleep(1.0)
        finally:
            codes = procs.stop()
    print("\nfault injection: " + "; ".join(report) + f"; total {time.monotonic() - t_test:.0f} s; exit codes {codes}")
    # the recording: every bag complete but those the killed recorder had open -- its current one, and any split
    # off within split_grace_s before the kill (episode changes: the sim's restart, the camera's loop; how many
    # depends on when they came, so no count) -- which recover. The loss bound scales with this run: the flush
    # interval (plus its 0.1 s tick) and the recorder's queueing lag as its diagnostics reported it before the kill
    rec_cfg = yaml.safe_load((CONFIG / "recorder_node.yaml").read_text())["recorder_node"]["ros__parameters"]
    flush_s, grace_s = float(rec_cfg["flush_interval_s"]), float(rec_cfg["split_grace_s"])
    kill_rec, t_kill_rec = kills["recorder_node"]
    lag_s = recorder_lag_s(diag, t_kill_rec - 5.0, t_kill_rec)
    bound_s = 3 * (flush_s + 0.1) + 3 * lag_s
    cut = [b for b in sorted(bags.iterdir()) if not (b / "metadata.yaml").exists()]
    assert cut, "no bag left open by the killed recorder"
    reps, unflushed = {}, {}
    for b in cut:
        try:
            reps[b.name] = recover_bag(b)
        except RecordingError:  # opened so shortly before the kill that none of it was flushed
            unflushed[b.name] = (kill_rec - b.stat().st_mtime_ns) * 1e-9  # s from its opening to the kill
    # all an unflushed bag held is within the loss bound: it was opened less than a bound before the kill
    assert all(0.0 <= s <= bound_s for s in unflushed.values()), (unflushed, bound_s)
    assert reps, f"nothing recovered from the bags the killed recorder had open: {unflushed}"
    assert all(r.recovered and r.end_ns is not None for r in reps.values()), reps
    for name, r in reps.items():  # each was the killed recorder's: it ends before the kill, and not long before
        before_s = (kill_rec - r.end_ns) * 1e-9
        assert -0.5 <= before_s <= grace_s + bound_s, (name, before_s, grace_s, bound_s)
    lost_s = (kill_rec - max(r.end_ns for r in reps.values())) * 1e-9
    assert lost_s <= bound_s + max(unflushed.values(), default=0.0), (
        f"the killed recorder's bag ends {lost_s:.2f} s before the kill (flush {flush_s:g} s, lag {lag_s:.3f} s)"
    )
    kept = sorted(b for b in bags.iterdir() if b.name not in unflushed)
    assert len(kept) >= 3, [b.name for b in kept]
    for bag in kept:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # a complete bag reads without the 'recovered' warning
            counts = describe_bag(bag).counts
        assert counts.get("/episode/metadata", 0) >= 2, (bag.name, counts)
    print(
        f"bags: {len(kept)} ({len(cut)} left open by the killed recorder, {len(unflushed)} unflushed, recovered "
        f"{sum(r.messages for r in reps.values())} messages); its newest message {lost_s * 1000:.0f} ms before the "
        f"kill (bound {bound_s:.2f} s)"
    )
