"""Run a list of tasks through one function: in this process, or one Ray task each (a local Ray instance of N
CPUs, or an existing cluster by address), with a tqdm bar over the completed tasks.

``fn`` must be a module-level function (Ray pickles it by reference: its module has to be importable on every
node) taking one picklable task and returning a picklable result. A task whose worker process dies is retried
``max_retries`` times by Ray; after that, or on any other failure Ray reports, ``on_error(task, message)`` makes its
result, so one task never loses the others.
"""

from __future__ import annotations

import logging
import math
import os
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from tqdm import tqdm

from hand_retarget_ros.batch.grid import Setting
from hand_retarget_ros.batch.tasks import ReplayTask, TaskResult, error_line, run_replay_task, write_json

log = logging.getLogger("hand_retarget_ros.batch")

T = TypeVar("T")
R = TypeVar("R")

SUMMARY_FILE = "summary.json"


@dataclass(frozen=True)
class RunConfig:
    """Where tasks run. ``workers`` 1 and no ``address``: in this process, no Ray. ``workers`` N > 1: a local Ray
    instance with N CPUs (started and stopped here). ``address``: an existing cluster (``ray start --head``'s
    ``IP:PORT``, ``auto``, or ``ray://HOST:10001``); ``workers`` is then the cluster's CPU count. ``max_retries``:
    Ray's retries of a task whose worker died. ``cpus_per_task``: the CPUs Ray reserves for each task."""

    workers: int = 1
    address: str | None = None
    max_retries: int = 3
    progress: bool = True
    cpus_per_task: float = 1.0

    def __post_init__(self) -> None:
        if self.workers < 1:
            raise ValueError(f"workers must be >= 1, got {self.workers}")
        if self.max_retries < 0:
            raise ValueError(f"max_retries must be >= 0, got {self.max_retries}")
        if not self.cpus_per_task > 0:
            raise ValueError(f"cpus_per_task must be > 0, got {self.cpus_per_task}")

    @property
    def uses_ray(self) -> bool:
        return self.address is not None or self.workers > 1


def map_tasks(
    fn: Callable[[T], R],
    tasks: Sequence[T],
    cfg: RunConfig,
    on_error: Callable[[T, str], R],
    desc: str = "tasks",
    info: dict[str, Any] | None = None,
) -> Iterator[tuple[int, R]]:
    """``(i, fn(tasks[i]))`` in completion order. ``info`` (if given) receives ``workers``: the CPUs the run had."""
    info = {} if info is None else info
    bar = tqdm(total=len(tasks), desc=desc, unit="task", disable=not cfg.progress, file=sys.stderr)
    try:
        if not cfg.uses_ray:
            info["workers"] = 1
            for i, t in enumerate(tasks):
                yield i, fn(t)
                bar.update()
            return
        yield from _map_ray(fn, tasks, cfg, on_error, info, bar)
    finally:
        bar.close()


def _map_ray(fn, tasks, cfg: RunConfig, on_error, info: dict[str, Any], bar: tqdm) -> Iterator[tuple[int, Any]]:
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    import ray  # heavy optional: ray (seconds to import; only the batch paths that ask for it use it)

    own = not ray.is_initialized()
    if own:
        kw: dict[str, Any] = {"log_to_driver": False, "logging_level": logging.WARNING, "include_dashboard": False}
        if cfg.address is None:
            kw["num_cpus"] = cfg.workers
        # "local": always a new instance of our own (None would join any Ray already running on this machine)
        ray.init(address=cfg.address or "local", **kw)
    try:
        info["workers"] = int(ray.cluster_resources().get("CPU", cfg.workers))
        remote = ray.remote(fn).options(num_cpus=cfg.cpus_per_task, max_retries=cfg.max_retries)
        pending = {remote.remote(t): i for i, t in enumerate(tasks)}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            i = pending.pop(done[0])
            try:
                r = ray.get(done[0])
            except ray.exceptions.RayError as e:  # the worker died max_retries + 1 times, or Ray lost the task
                log.warning("task %d failed in Ray: %s", i, error_line(e).splitlines()[0])
                r = on_error(tasks[i], error_line(e))
            bar.update()
            yield i, r
    finally:
        if own:
            ray.shutdown()


def noop(x: T) -> T:
    """The empty task: what bench/bench_batch.py runs to measure what Ray adds per task."""
    return x


@dataclass
class BatchResult:
    """A replay batch: its results in task order, the settings, its wall time and the CPUs it ran on."""

    results: list[TaskResult]
    settings: list[Setting]
    wall_s: float
    workers: int

    def doc(self, full: bool = False) -> dict[str, Any]:
        """The ``--json`` object (``full``: each result's metrics too, as summary.json holds them)."""
        rows = []
        for r in self.results:
            row = r.row()
            if full:
                row.update({"metrics": r.metrics, "task_wall_s": r.wall_s})
            rows.append(row)
        return {
            "results": rows,
            "settings": [s.describe() for s in self.settings],
            "wall_s": self.wall_s,
            "workers": self.workers,
        }


def failed_result(task: ReplayTask, message: str) -> TaskResult:
    return TaskResult(task.index, task.bag, task.bag_name, task.setting, error=message)


#: s between two rewrites of summary.json while a batch runs (each task's own metrics.json is written at once)
SUMMARY_EVERY_S = 2.0


def run_replays(
    tasks: list[ReplayTask], settings: list[Setting], cfg: RunConfig, out: Path | None = None
) -> BatchResult:
    """Run replay tasks; with ``out``, ``out/summary.json`` holds the tasks done so far (rewritten after a completed
    task, at most every :data:`SUMMARY_EVERY_S`: what is done is on disk whatever happens to the rest) and all of
    them at the end (``"complete": true``)."""
    t0 = last = time.perf_counter()
    done: dict[int, TaskResult] = {}
    info: dict[str, Any] = {}

    def result(wall: float) -> BatchResult:
        return BatchResult([done[i] for i in sorted(done)], settings, wall, info.get("workers", cfg.workers))

    for i, r in map_tasks(run_replay_task, tasks, cfg, failed_result, desc="replay-batch", info=info):
        done[i] = r
        now = time.perf_counter()
        if out is not None and (now - last >= SUMMARY_EVERY_S or len(done) == 1):
            write_json(out / SUMMARY_FILE, {"complete": False, **result(now - t0).doc(full=True)})
            last = now
    res = result(time.perf_counter() - t0)
    if out is not None:
        write_json(out / SUMMARY_FILE, {"complete": True, **res.doc(full=True)})
    return res


@dataclass(frozen=True)
class SettingStats:
    """Per setting: bags tried, replayed (no error), lifting ratio mean and s.e.m. over those, successes."""

    setting: str
    bags: int
    ok: int
    lifting_mean: float
    lifting_sem: float
    successes: int


def setting_stats(res: BatchResult) -> list[SettingStats]:
    out = []
    for s in res.settings:
        rows = [r for r in res.results if r.setting == s.name]
        good = np.array([r.metrics["lifting_ratio"] for r in rows if r.error is None], float)
        mean = float(good.mean()) if good.size else math.nan
        sem = float(good.std(ddof=1) / math.sqrt(good.size)) if good.size > 1 else math.nan
        wins = sum(bool(r.metrics.get("success")) for r in rows if r.error is None)
        out.append(SettingStats(s.name or "(flags)", len(rows), int(good.size), mean, sem, wins))
    return out


def summary_lines(res: BatchResult) -> list[str]:
    """The table per setting (lifting ratio mean ± s.e.m. and success count over the replayed bags), then one line
    per failed task."""
    stats = setting_stats(res)
    w = max([7, *(len(s.setting) for s in stats)])
    lines = [f"{'setting':<{w}}  bags  failed  lifting ratio      success"]
    for s in stats:
        lr = "-" if math.isnan(s.lifting_mean) else f"{s.lifting_mean:.3f}"
        lr += "" if math.isnan(s.lifting_sem) else f" ± {s.lifting_sem:.3f}"
        lines.append(f"{s.setting:<{w}}  {s.bags:4d}  {s.bags - s.ok:6d}  {lr:<17s}  {s.successes}/{s.ok}")
    lines += [f"error {r.bag_name} [{r.setting or '-'}]: {r.error}" for r in res.results if r.error]
    return lines
