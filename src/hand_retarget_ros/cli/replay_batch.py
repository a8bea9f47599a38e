"""`hand-retarget replay-batch`: many bags x parameter settings through `replay`, in-process or on Ray."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from hand_retarget_ros.batch.flags import add_where_flags, non_negative_int
from hand_retarget_ros.batch.grid import GridAxis, Setting, grid_settings, parse_axis
from hand_retarget_ros.batch.runner import SUMMARY_FILE, RunConfig, run_replays, summary_lines
from hand_retarget_ros.batch.tasks import find_bags, plan_replays
from hand_retarget_ros.cli.arguments import add_hand_scene_arguments
from hand_retarget_ros.cli.replay import add_method_arguments, replay_options
from hand_retarget_ros.method.replay_flags import replay_config, replay_parameters


def add_replay_batch_arguments(sub: argparse._SubParsersAction) -> None:
    r = sub.add_parser(
        "replay-batch",
        help="replay many bags, optionally under a grid of parameter settings, one task per bag x setting, "
        "in-process or on Ray (local or a cluster); per-task outputs, summary.json and a table per setting",
        description="Each task is exactly `hand-retarget replay BAG` with the flags below and the setting's values "
        "(same seeds, same results). A bag that cannot be replayed gets its error in the table and summary.json; "
        "the others complete. Exit code 0, or 1 when a task failed. docs/scale_out.md: clusters, shared storage, "
        "ray job submit, costs.",
    )
    r.add_argument(
        "bags", nargs="+", metavar="BAG_OR_DIR", help="bags (.mcap, .db3, rosbag2 folders) or folders of bags"
    )
    r.add_argument(
        "--out",
        required=True,
        type=Path,
        help="output folder: OUT/<bag>/ (OUT/<bag>/<setting>/ with --grid) gets replay.mcap and metrics.json (or "
        "error.json), OUT/summary.json every result (rewritten after each task)",
    )
    add_method_arguments(r)
    r.add_argument(
        "--grid",
        action="append",
        type=grid_axis_arg,
        default=[],
        metavar="KEY=V1,V2,...",
        help="sweep a retarget parameter over these values (repeatable: every combination runs): a parameter of "
        "the table (w_task, swarm, iterations, method, eval_mode, seed, ...), its RetargetConfig field "
        "(pso.swarm, weights.w_task) or its flag's name (iters, eval); the other flags set the rest. "
        "w_pose follows each w_task (1 - w_task) unless given",
    )
    add_where_flags(
        r,
        workers_help="tasks at once on this machine: 1 (default) runs them in this process without Ray; N > 1 "
        "starts a local Ray instance with N CPUs (no cluster needed) and stops it at the end",
        ray_help="run on an existing Ray cluster: the head's IP:PORT (`ray start --head` prints it), 'auto' (the "
        "cluster of this node, as under `ray job submit`) or ray://HOST:10001; bags must be readable at the same "
        "path on every node (shared storage)",
        retries_help="Ray retries of a task whose worker process died (default 3); a bag that fails to replay is not "
        "retried",
        retries_type=non_negative_int,
    )
    r.add_argument(
        "--cpus-per-task",
        type=float,
        default=1.0,
        help="CPUs Ray reserves for each task (default 1; with --eval physics and --threads T, T is fair)",
    )
    r.add_argument("--no-bags", action="store_true", help="write only the metrics, no replay.mcap per task")
    r.add_argument("--overwrite", action="store_true", help="reuse an OUT that already holds a summary.json")
    r.add_argument(
        "--json",
        action="store_true",
        help='print one JSON object on the last line: {"results": [{"bag", "setting", "lifting_ratio", "success", '
        '"max_lift", "error"}...], "settings": [...], "wall_s", "workers"}',
    )
    r.add_argument("--no-progress", action="store_true", help="hide the progress bar (completed tasks)")
    add_hand_scene_arguments(r)
    r.set_defaults(func=cmd_replay_batch)


def grid_axis_arg(text: str) -> GridAxis:
    try:
        return parse_axis(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def batch_settings(a: argparse.Namespace) -> list[Setting]:
    """The settings of ``--grid`` on top of the flags (one unnamed setting without a grid)."""
    if not a.grid:
        return [Setting("", replay_config(a))]
    return grid_settings(replay_parameters(a), a.grid)


def cmd_replay_batch(a: argparse.Namespace) -> int:
    if not a.cpus_per_task > 0:
        raise ValueError(f"--cpus-per-task must be > 0, got {a.cpus_per_task}")
    settings = batch_settings(a)
    bags = find_bags(a.bags)
    if (a.out / SUMMARY_FILE).exists() and not a.overwrite:
        raise FileExistsError(f"{a.out / SUMMARY_FILE} exists (an earlier batch); pass --overwrite to reuse {a.out}")
    a.out.mkdir(parents=True, exist_ok=True)
    if Path(a.hand).is_file():  # a hand YAML given by path: the workers' working folder is not ours
        a.hand = str(Path(a.hand).absolute())
    opts = replay_options(a, progress=False)
    tasks = plan_replays(bags, settings, opts, a.out, write_bags=not a.no_bags)
    cfg = RunConfig(a.workers, a.ray, a.max_retries, not a.no_progress, a.cpus_per_task)
    res = run_replays(tasks, settings, cfg, a.out)
    for line in summary_lines(res):
        print(line)
    failed = sum(r.error is not None for r in res.results)
    print(
        f"{len(tasks)} tasks ({len(bags)} bags x {len(settings)} settings), {failed} failed, in {res.wall_s:.1f} s "
        f"on {res.workers} CPU{'s' if res.workers != 1 else ''}; wrote {a.out / SUMMARY_FILE}"
    )
    if a.json:
        print(json.dumps(res.doc()))
    return 1 if failed else 0
