"""One replay task: a bag under one setting, replayed exactly as ``hand-retarget replay`` replays it.

A task is a small picklable record (the bag's path, the replay options with the setting's ``RetargetConfig``, its
output folder): Ray ships it to a worker, which reads the bag from the path (shared storage, or the same machine).
Whatever stops a task (a corrupt or unreadable bag, wrong topics, a failing simulation) becomes its
``TaskResult.error``; the other tasks go on.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from hand_retarget_ros.batch.grid import Setting
from hand_retarget_ros.episodes.replay import ReplayOptions, replay_bag

#: suffixes of single-file bags; a folder with metadata.yaml is a rosbag2 bag
BAG_SUFFIXES = (".mcap", ".db3")
#: file names in each task's output folder
OUT_BAG, METRICS_FILE, ERROR_FILE = "replay.mcap", "metrics.json", "error.json"


@dataclass(frozen=True)
class ReplayTask:
    """Replay ``bag`` with ``options`` (its ``retarget`` is the setting's); write into ``out_dir`` (None: nothing
    written). ``index``: its place in the batch (results come back in completion order)."""

    index: int
    bag: str
    bag_name: str
    setting: str
    options: ReplayOptions
    out_dir: str | None = None
    write_bag: bool = True


@dataclass
class TaskResult:
    """A task's outcome: the metrics ``replay --json`` prints, or ``error`` (one line) and no metrics."""

    index: int
    bag: str
    bag_name: str
    setting: str
    metrics: dict[str, Any] = field(default_factory=dict)
    error: str | None = None
    wall_s: float = 0.0

    def row(self) -> dict[str, Any]:
        """The ``--json`` row: bag, setting, lifting_ratio, success, max_lift, error (None where it failed)."""
        m = self.metrics
        return {
            "bag": self.bag,
            "setting": self.setting,
            "lifting_ratio": m.get("lifting_ratio"),
            "success": m.get("success"),
            "max_lift": m.get("max_lift"),
            "error": self.error,
        }


def is_bag(p: Path) -> bool:
    return (p.is_file() and p.suffix in BAG_SUFFIXES) or (p.is_dir() and (p / "metadata.yaml").is_file())


def find_bags(paths: list[str | Path]) -> list[Path]:
    """The bags that ``paths`` name: a bag (file or rosbag2 folder, or any path that is not a folder: its task
    reports why it cannot be read) as is, a folder of bags as its bags in name order. Raises ``ValueError`` for a
    folder that holds no bag."""
    out: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir() and not is_bag(p):
            found = sorted(c for c in p.iterdir() if is_bag(c))
            if not found:
                raise ValueError(f"{p}: no bags in this folder (*.mcap, *.db3 or rosbag2 folders)")
            out += found
        else:
            out.append(p)
    return out


def bag_names(bags: list[Path]) -> list[str]:
    """A distinct folder name per bag: its stem, then ``-2``, ``-3``, ... for repeated stems."""
    seen: dict[str, int] = {}
    names = []
    for b in bags:
        stem = b.name.removesuffix(b.suffix) if b.suffix in BAG_SUFFIXES else b.name
        seen[stem] = seen.get(stem, 0) + 1
        names.append(stem if seen[stem] == 1 else f"{stem}-{seen[stem]}")
    return names


def plan_replays(
    bags: list[Path],
    settings: list[Setting],
    options: ReplayOptions,
    out: Path | None,
    write_bags: bool = True,
) -> list[ReplayTask]:
    """One task per bag x setting (bag-major): outputs in ``out/<bag>/`` (one setting without a name) or
    ``out/<bag>/<setting>/``. The bags' paths are made absolute (a worker's working folder is not ours)."""
    opts = replace(options, progress=False, video=None)
    tasks = []
    for bag, name in zip(bags, bag_names(bags), strict=True):
        for s in settings:
            where = None
            if out is not None:
                where = out / name / s.name if s.name else out / name
            tasks.append(
                ReplayTask(
                    len(tasks),
                    str(bag.absolute()),
                    name,
                    s.name,
                    replace(opts, retarget=s.config),
                    None if where is None else str(where.absolute()),
                    write_bags,
                )
            )
    return tasks


def write_json(path: Path, doc: Any) -> None:
    """``doc`` as JSON into ``path``, replaced whole (a reader never sees half a file)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    tmp.replace(path)


def error_line(e: BaseException) -> str:
    text = " ".join(str(e).split())
    return f"{type(e).__name__}: {text}" if text else type(e).__name__


def run_replay_task(task: ReplayTask) -> TaskResult:
    """Replay one task (the code path of ``hand-retarget replay``: :func:`replay_bag` with the same options and
    seed); writes ``replay.mcap`` (``write_bag``) and ``metrics.json``, or ``error.json``, into its folder."""
    t0 = time.perf_counter()
    res = TaskResult(task.index, task.bag, task.bag_name, task.setting)
    out = None if task.out_dir is None else Path(task.out_dir)
    try:
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
        out_bag = out / OUT_BAG if out is not None and task.write_bag else None
        res.metrics = replay_bag(task.bag, out_bag, task.options, overwrite=True).metrics
    except Exception as e:  # any failure of this bag is its result; the batch goes on
        res.error = error_line(e)
    res.wall_s = time.perf_counter() - t0
    if out is not None and out.is_dir():
        doc = {"bag": task.bag, "setting": task.setting}
        write_json(out / (ERROR_FILE if res.error else METRICS_FILE), {**doc, "error": res.error, **res.metrics})
    return res
