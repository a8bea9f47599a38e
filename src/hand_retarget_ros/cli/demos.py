"""`hand-retarget demos collect | build`: demonstration bags from synthetic operators, and the Minari dataset
built from bags (the work is in :mod:`gail_policy.demos`; docs/imitation.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

from gail_policy.demo_data import DATASET_ID
from gail_policy.demos import CollectConfig, build_dataset, collect_demos
from gail_policy.env import GLOBAL_ACTIONS, GraspEnvConfig
from gail_policy.observation import ObservationConfig
from hand_pose_estimator.noise_registry import NOISE_NAMES, noise_arg
from hand_retarget_ros.batch.flags import add_where_flags
from hand_retarget_ros.batch.runner import RunConfig
from hand_retarget_ros.config import DEFAULT_HAND, DEFAULT_SCENE


def add_demos_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="demos_cmd", required=True)
    c = sub.add_parser(
        "collect",
        help="synthetic operators retargeted offline (Hybrid PSO, shipped defaults) into episode bags in the "
        "recorder's format, with the sim state; keeps the successful ones",
    )
    c.add_argument("--episodes", type=int, default=10, help="operators to try (default 10)")
    c.add_argument("--out", required=True, type=Path, help="directory that receives one bag per kept episode")
    c.add_argument(
        "--noise",
        nargs="+",
        type=noise_arg,
        default=["none"],
        help=f"skeleton noise specs used in turn ({', '.join(NOISE_NAMES)}; docs/noise_models.md; default none)",
    )
    c.add_argument("--seed", type=int, default=0, help="episode i uses operator seed SEED + i (default 0)")
    c.add_argument("--rate", type=float, default=30.0, help="operator = control rate in Hz (default 30)")
    c.add_argument("--keep-failed", action="store_true", help="keep the unsuccessful episodes' bags too")
    c.add_argument("--hand", default=DEFAULT_HAND, help=f"hand-mapping YAML (default {DEFAULT_HAND})")
    c.add_argument("--scene", default=DEFAULT_SCENE, help=f"scene YAML (default config/{DEFAULT_SCENE})")
    add_where_flags(
        c,
        workers_help="episodes at once on this machine: 1 (default) in this process; N > 1 on a local Ray instance "
        "of N CPUs (the same episodes and bags as serial: each is set by its operator seed)",
        ray_help="run the episodes on an existing Ray cluster (IP:PORT, auto, ray://HOST:10001; docs/scale_out.md); "
        "--out must be on storage every node shares",
    )
    c.set_defaults(func=cmd_demos_collect)
    b = sub.add_parser("build", help="episode bags -> Minari dataset of (observation, action) at the control rate")
    b.add_argument("bags", nargs="+", help="bag directories, or directories of bags")
    b.add_argument("--out", required=True, type=Path, help=f"dataset directory (Minari id {DATASET_ID} inside)")
    b.add_argument("--all", action="store_true", help="include the unsuccessful episodes")
    b.add_argument("--overwrite", action="store_true", help="replace an existing dataset under --out")
    b.add_argument(
        "--global-action", choices=GLOBAL_ACTIONS, default="relative", help="the base DoFs' action convention"
    )
    b.add_argument(
        "--observe-base",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="observe the base (global) joints, i.e. the hand's world pose (default on; the authors' state has it "
        "off, and then the policy cannot see its own drift; always on with --global-action absolute)",
    )
    b.add_argument(
        "--joint-velocities",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="observe the joints' velocities (default off: with them, BC copies its own motion; the authors' state "
        "has them on; docs/imitation.md has the measurement)",
    )
    b.add_argument("--hand", default=DEFAULT_HAND, help=f"hand-mapping YAML (default {DEFAULT_HAND})")
    b.add_argument("--scene", default=DEFAULT_SCENE, help=f"scene YAML (default config/{DEFAULT_SCENE})")
    b.set_defaults(func=cmd_demos_build)


def cmd_demos_collect(a: argparse.Namespace) -> int:
    cfg = CollectConfig(
        out=a.out,
        episodes=a.episodes,
        noise=tuple(a.noise),
        seed=a.seed,
        hand=a.hand,
        scene=a.scene,
        rate_hz=a.rate,
        keep_failed=a.keep_failed,
    )
    r = collect_demos(cfg, RunConfig(workers=a.workers, address=a.ray, max_retries=a.max_retries))
    print(
        f"yield {r.successes}/{r.attempted} ({100 * r.yield_rate:.0f} %) successful in {r.seconds:.1f} s; "
        f"{len(r.bags)} bags in {a.out}"
    )
    return 0


def cmd_demos_build(a: argparse.Namespace) -> int:
    # an absolute base target is a world position: the observation then always includes the base joints
    obs = ObservationConfig(
        include_base=a.observe_base or a.global_action == "absolute", joint_velocities=a.joint_velocities
    )
    env = GraspEnvConfig(hand=a.hand, scene=a.scene, global_action=a.global_action, observation=obs)
    r = build_dataset(a.bags, a.out, env, include_failed=a.all, overwrite=a.overwrite)
    for s in r.skipped:
        print(f"skipped {s}")
    print(f"dataset {r.dataset_id} in {r.dataset_dir}: {r.episodes} episodes, {r.steps} steps ({r.seconds:.1f} s)")
    return 0
