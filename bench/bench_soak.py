"""Soak of the closed loop (issue 14): the synthetic camera -> hpe_node -> retarget_node -> sim_node, recorder_node,
with a looping source (``hand-retarget teleop --loop``: a new operator seed and a new episode bag per pass), for
``--minutes`` (10 by default).

Prints, per node, the resident set size at the start (after the first minute's warm-up sample: the first
sample once actions flow) and at the end, and per minute the actions rate, the frame latency (a skeleton
frame's first actions: camera stamp -> actions, p50 / p95), camera frames, frames the HPE left unanswered
(dropped while busy); then the recorded bags: complete ones (``metadata.yaml`` and an indexed MCAP) and
whether every bag reads back (``hand_retarget_ros.bags.read``). Goals: RSS growth <= 5 %, no rate decay, no
frame-loss trend, every bag readable. RSS comes from ``/proc/<pid>/status`` (VmRSS).

    nice -n 10 python bench/bench_soak.py --minutes 3
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import threading
import time
import warnings
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from hand_retarget_ros.bags.mcap_stream import is_complete_mcap  # noqa: E402
from hand_retarget_ros.bags.read import describe_bag  # noqa: E402
from hand_retarget_ros.launcher import Teleop, TeleopOptions  # noqa: E402


def rss_mb(pid: int) -> float | None:
    """Resident set size of a process in MiB (None when it is gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


class Sampler(threading.Thread):
    """Every second while actions flow: each node's RSS; at each minute boundary (from the first actions): the
    monitor's counters."""

    def __init__(self, tele: Teleop) -> None:
        super().__init__(daemon=True, name="soak-sampler")
        self.tele = tele
        self.done = threading.Event()
        self.rss: dict[str, list[tuple[float, float]]] = {}
        self.minutes: list[dict[str, Any]] = []
        self.t0: float | None = None

    def run(self) -> None:
        last_counts = (0, 0)
        while not self.done.wait(1.0):
            mon = self.tele.monitor
            if mon is None:
                continue
            with mon.lock:
                s = mon.stats
                first = s.first_action_t
                answered = len(s.hpe_errors_mm) + s.no_hand
                counts = (s.gt_frames, answered)
                last_action = s.last_action_t
            now = time.monotonic()
            if first is None or now - last_action > 1.0:  # before the stream, or stopping: not the soak
                continue
            if self.t0 is None:
                self.t0 = now
            for name, child in list(self.tele.procs.children.items()):
                mb = rss_mb(child.proc.pid)
                if mb is not None:
                    self.rss.setdefault(name, []).append((now - self.t0, mb))
            if now - self.t0 >= 60.0 * (len(self.minutes) + 1):
                self.minutes.append(self._minute(mon, len(self.minutes), counts, last_counts))
                last_counts = counts

    def _minute(self, mon: Any, k: int, counts: tuple[int, int], last: tuple[int, int]) -> dict[str, Any]:
        a, b = self.t0 + 60.0 * k, self.t0 + 60.0 * (k + 1)
        with mon.lock:
            s = mon.stats
            t = np.asarray(s.latency_t)
            ft, fl = np.asarray(s.frame_latency_t), np.asarray(s.frame_latencies_ms)
            episode = s.episode
        lat = fl[(ft >= a) & (ft < b)] if ft.size else fl
        cam, ans = counts[0] - last[0], counts[1] - last[1]
        return {
            "minute": k + 1,
            "actions_hz": float(((t >= a) & (t < b)).sum() / 60.0) if t.size else 0.0,
            "frame_latency_p50_ms": float(np.percentile(lat, 50)) if lat.size else None,
            "frame_latency_p95_ms": float(np.percentile(lat, 95)) if lat.size else None,
            "camera_frames": cam,
            "hpe_unanswered": cam - ans,
            "episode": episode,
        }


def check_bag(bag: Path) -> dict[str, Any]:
    complete = (bag / "metadata.yaml").exists() and all(is_complete_mcap(p) for p in bag.glob("*.mcap"))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            n = sum(describe_bag(bag).counts.values())
        return {"bag": bag.name, "complete": complete, "reads": True, "messages": n}
    except Exception as e:  # noqa: BLE001 - reported in the table
        return {"bag": bag.name, "complete": complete, "reads": False, "error": str(e)}


def fmt(x: float | None, spec: str = ".1f") -> str:
    return "-" if x is None else format(x, spec)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--minutes", type=float, default=10.0, help="soak duration in minutes (default 10)")
    p.add_argument("--seed", type=int, default=0, help="the first pass's synthetic operator seed")
    p.add_argument("--out", default=None, help="write the results as JSON here")
    p.add_argument("--keep", default=None, help="keep the bags and logs in this folder (default: a temporary one)")
    a = p.parse_args()
    root = Path(a.keep) if a.keep else Path(tempfile.mkdtemp(prefix="bench_soak_"))
    opts = TeleopOptions(
        record=True,
        loop=True,
        duration=60.0 * a.minutes,
        seed=a.seed,
        output_dir=str(root / "bags"),
        log_dir=str(root / "logs"),
        status="off",
        startup_timeout=120.0,
    )
    tele = Teleop(opts)
    sampler = Sampler(tele)
    sampler.start()
    try:
        summary = tele.run()
    finally:
        sampler.done.set()
        sampler.join(timeout=5)
        tele.close()
    print(f"soak: {a.minutes:g} min, stop: {summary['stop_reason'] or summary['error']}, logs {root / 'logs'}")
    print("\n| node | RSS start (MiB) | RSS end (MiB) | growth | goal <= 5 % |\n|---|---|---|---|---|")
    rss_rows = {}
    for name, samples in sorted(sampler.rss.items()):
        start, end = samples[0][1], samples[-1][1]
        growth = 100.0 * (end - start) / start
        rss_rows[name] = {"start_mb": start, "end_mb": end, "growth_pct": growth}
        print(f"| {name} | {start:.1f} | {end:.1f} | {growth:+.1f} % | {'yes' if growth <= 5.0 else 'NO'} |")
    print(
        "\n| minute | actions (Hz) | frame latency p50 / p95 (ms) | camera frames | HPE unanswered | episode |\n"
        "|---|---|---|---|---|---|"
    )
    for m in sampler.minutes:
        print(
            f"| {m['minute']} | {m['actions_hz']:.1f} | {fmt(m['frame_latency_p50_ms'])} / "
            f"{fmt(m['frame_latency_p95_ms'])} | {m['camera_frames']} | {m['hpe_unanswered']} | {m['episode']} |"
        )
    bags = [check_bag(Path(b)) for b in summary["bags"]]
    complete = sum(b["complete"] for b in bags)
    print(
        f"\nbags: {len(bags)}, complete {complete}, all read: {all(b['reads'] for b in bags)}; "
        f"live: {summary['live'].get('actions_rate_hz', 0):.1f} Hz actions, exit codes {summary['exit_codes']}"
    )
    for b in bags:
        if not b["complete"] or not b["reads"]:
            print(f"  {b}")
    rates = [m["actions_hz"] for m in sampler.minutes]
    if len(rates) >= 2:
        print(f"rate first -> last minute: {rates[0]:.1f} -> {rates[-1]:.1f} Hz ({rates[-1] - rates[0]:+.1f})")
    if a.out:
        Path(a.out).write_text(
            json.dumps({"rss": rss_rows, "minutes": sampler.minutes, "bags": bags, "summary": summary}, default=str)
        )
    return 0 if summary["error"] is None else 1


if __name__ == "__main__":
    raise SystemExit(main())
