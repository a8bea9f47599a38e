"""Demonstrations as rosbags, and the dataset built from them (docs/imitation.md).

* :func:`collect_demos` (``hand-retarget demos collect``): synthetic operators (seeds, the given skeleton noise
  models in turn) retargeted offline with the shipped defaults (:func:`hand_retarget_ros.episodes.replay.replay_frames`,
  ``RetargetConfig()``) into episode bags in the recorder's format: the sim topics, the skeleton stream,
  ``/episode/metadata`` (start + stop, with ``success`` and ``metrics``) and ``metadata.yaml`` custom_data, plus
  ``/sim/state`` after every step and ``/sim/initial_state`` (once: the state the first step starts from), both in
  the /sim/state layout (full physics state, then ctrl; docs/contracts.md).
* :func:`build_dataset` (``hand-retarget demos build``): bags -> (observation, action) per control step with the
  environment's :class:`~gail_policy.observation.Observer` and :class:`~gail_policy.env.ActionCodec`, stored as a
  Minari dataset plus ``initial_states.npy`` (the env's reset states); read back by
  :func:`gail_policy.demo_data.load_demos`.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import time
import warnings
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import gymnasium as gym
import minari
import mujoco
import numpy as np
from minari.data_collector import EpisodeBuffer
from tqdm import tqdm

from gail_policy import ENV_ID
from gail_policy.demo_data import BUILD_INDEX, DATASET_ID, INITIAL_STATES_FILE
from gail_policy.env import ActionCodec, GraspEnv, GraspEnvConfig
from gail_policy.observation import Observer
from hand_pose_estimator.noise_registry import make_noise
from hand_pose_estimator.operator.synth_bag import synthesize, write_skeleton_stream
from hand_pose_estimator.operator.synthetic_operator import OperatorConfig
from hand_retarget_ros import topics
from hand_retarget_ros.bags.read import SkeletonBag, SkeletonFrame, read_topic_arrays
from hand_retarget_ros.bags.typestore import STRING_TYPE, BagError, msg_class
from hand_retarget_ros.bags.write import BagWriter
from hand_retarget_ros.batch.runner import RunConfig, map_tasks
from hand_retarget_ros.config import DEFAULT_HAND, DEFAULT_SCENE, load_scene
from hand_retarget_ros.episodes.metadata import (
    EPISODE_METADATA_TOPIC,
    custom_data_from_metadata,
    episode_metadata_json,
    read_episode_metadata,
)
from hand_retarget_ros.episodes.replay import ReplayOptions, replay_frames
from hand_retarget_ros.method.retarget import RetargetConfig
from hand_retarget_ros.model.hand_model import HandModel
from hand_retarget_ros.model.sim import FULL_STATE

STATE_TOPIC = topics.bag(topics.SIM_STATE)
INITIAL_STATE_TOPIC = topics.bag(topics.SIM_INITIAL_STATE)
ACTIONS_TOPIC = topics.bag(topics.ACTIONS)
JOINTS_TOPIC = topics.bag(topics.JOINT_STATES)
OBJECT_TOPIC = topics.bag(topics.OBJECT_POSE)
T0_NS = 1_700_000_000_000_000_000


@dataclass
class CollectConfig:
    out: Path
    episodes: int = 10
    noise: tuple[str, ...] = ("none",)  # skeleton noise specs (docs/noise_models.md), used in turn
    seed: int = 0  # episode i uses operator seed seed + i
    hand: str = DEFAULT_HAND
    scene: str = DEFAULT_SCENE
    rate_hz: float = 30.0  # operator rate = control rate of the bag
    operator: OperatorConfig = field(default_factory=OperatorConfig)  # template: seed and rate_hz are set per episode
    retarget: RetargetConfig = field(default_factory=RetargetConfig)  # the shipped defaults
    keep_failed: bool = False
    progress: bool = True


@dataclass
class CollectResult:
    bags: list[Path]  # kept bags
    attempted: int
    successes: int
    seconds: float

    @property
    def yield_rate(self) -> float:
        return self.successes / self.attempted if self.attempted else 0.0


def collect_demos(cfg: CollectConfig, run: RunConfig | None = None) -> CollectResult:
    """Try ``cfg.episodes`` operators and keep the successful bags. ``run``: where the episodes run (default: in this
    process; ``RunConfig(workers=N)`` or ``address=...``: one Ray task each, the same episodes and bags, since each
    is set by its operator seed)."""
    if cfg.episodes < 1 or not cfg.noise:
        raise ValueError(f"demos collect: need episodes >= 1 and at least one noise spec, got {cfg.episodes}")
    for spec in cfg.noise:  # bad specs fail before any work
        make_noise(spec)
    load_scene(cfg.scene)
    cfg = replace(cfg, out=cfg.out.absolute())
    cfg.out.mkdir(parents=True, exist_ok=True)
    run = RunConfig(progress=cfg.progress) if run is None else run
    if run.uses_ray:  # a YAML given by a path relative to here: the workers' working folder is not ours
        paths = {"hand": cfg.hand, "scene": cfg.scene}
        cfg = replace(cfg, **{k: str(Path(v).absolute()) for k, v in paths.items() if Path(v).is_file()})
    t0 = time.perf_counter()
    done: dict[int, bool | str] = {}
    for i, ok in map_tasks(collect_episode, [(cfg, i) for i in range(cfg.episodes)], run, episode_failed, "demos"):
        done[i] = ok
    bad = [v for v in done.values() if isinstance(v, str)]
    if bad:
        raise ValueError(f"demos collect: {bad[0]}")
    successes = sum(bool(done[i]) for i in range(cfg.episodes))
    kept = [cfg.out / f"demo_seed{cfg.seed + i:05d}" for i in range(cfg.episodes) if done[i] or cfg.keep_failed]
    return CollectResult(kept, cfg.episodes, successes, time.perf_counter() - t0)


def episode_failed(task: tuple[CollectConfig, int], message: str) -> str:
    return f"episode {task[1]} (operator seed {task[0].seed + task[1]}): {message}"


def collect_episode(task: tuple[CollectConfig, int]) -> bool:
    """Episode ``i`` of ``cfg`` (operator seed ``cfg.seed + i``, noise ``cfg.noise[i % n]``) into its bag; the bag
    is removed again when the episode failed and ``keep_failed`` is off. Returns its success."""
    cfg, i = task
    setup = load_scene(cfg.scene)
    seed, spec = cfg.seed + i, cfg.noise[i % len(cfg.noise)]
    op = OperatorConfig(**{**cfg.operator.__dict__, "seed": seed, "rate_hz": cfg.rate_hz})
    res = synthesize(cfg.hand, setup.scene, op, make_noise(spec), setup.camera)
    stamps = T0_NS + res.demo.stamps_ns
    frames = [
        SkeletonFrame(int(s), None if res.dropped[k] else res.noisy_cam[k], setup.camera_frame_id)
        for k, s in enumerate(stamps)
    ]
    bag = SkeletonBag(frames, (res.demo.object_pos, res.demo.object_quat), cfg.rate_hz)
    path = cfg.out / f"demo_seed{seed:05d}"
    opts = ReplayOptions(
        hand=cfg.hand,
        scene=setup.scene,
        camera=setup.camera,
        retarget=cfg.retarget,
        progress=False,
        record_state=True,
    )
    meta = {
        "episode": i,
        "bag": path.name,
        "started_ns": int(stamps[0]),
        "object": setup.scene.object.shape,
        "method": cfg.retarget.method,
        "eval": cfg.retarget.eval_mode,
        "parameters": {"demos collect": {"seed": seed, "noise": spec, "rate_hz": cfg.rate_hz, "hand": cfg.hand}},
        "info": {"source": "hand-retarget demos collect", "operator_seed": seed, "noise": spec},
    }
    with BagWriter(path, overwrite=True) as w:
        w.write(EPISODE_METADATA_TOPIC, STRING_TYPE, int(stamps[0]), string_msg("start", meta))
        write_skeleton_stream(
            w,
            stamps,
            res.noisy_cam,
            res.dropped,
            setup.camera.to_camera(res.demo.skeleton_world),
            setup.camera_frame_id,
        )
        out = replay_frames(bag, opts, w)
        m = out.metrics
        stop = {**meta, "success": m["success"], "metrics": m, "counts": dict(w.counts), "stop_reason": "end"}
        w.write(EPISODE_METADATA_TOPIC, STRING_TYPE, int(stamps[-1]) + 1, string_msg("stop", stop))
        for key, value in custom_data_from_metadata({"phase": "stop", **stop}).items():
            w.set_custom_data(key, value)
    if not (m["success"] or cfg.keep_failed):
        shutil.rmtree(path, ignore_errors=True)
    return bool(m["success"])


def string_msg(phase: str, meta: dict):
    """A ``std_msgs/String`` /episode/metadata message (:func:`episode_metadata_json`)."""
    return msg_class(STRING_TYPE)(data=episode_metadata_json(phase, **meta))


# --- bags -> dataset ----------------------------------------------------------------------------
@dataclass
class DemoEpisode:
    """One demonstration bag at the control rate: T steps."""

    path: Path
    success: bool | None  # the stop metadata's flag (None: the bag has none)
    rate_hz: float
    initial_state: np.ndarray  # /sim/state layout: the state step 0 starts from
    observations: np.ndarray  # (T + 1, n_obs): before step 0, after each step
    actions: np.ndarray  # (T, n_act) normalised, the env's convention
    targets: np.ndarray  # (T, n_act) the recorded /hand_model/actions (joint targets)
    joint_positions: np.ndarray  # (T, n_act) the recorded /hand_model/joint_states after each step
    object_z: np.ndarray  # (T,) object height after each step


@dataclass
class BuildResult:
    dataset_dir: Path
    dataset_id: str
    episodes: int
    steps: int
    skipped: list[str]  # "bag: why"
    seconds: float


def find_bags(paths: list[str | Path]) -> list[Path]:
    """Bag directories / .mcap files among ``paths``; a directory that is no bag contributes the bags in it."""
    out: list[Path] = []
    for p in map(Path, paths):
        if not p.exists():
            raise FileNotFoundError(f"demos build: {p} does not exist")
        if p.is_file() or (p / "metadata.yaml").exists() or any(p.glob("*.mcap")):
            out.append(p)
        else:
            out += sorted(c for c in p.iterdir() if (c / "metadata.yaml").exists() or c.suffix == ".mcap")
    return out


def bag_success(path: Path) -> bool | None:
    stops = [m for m in read_episode_metadata(path) if m.get("phase") == "stop" and "success" in m]
    return bool(stops[-1]["success"]) if stops else None


def joint_arrays(msgs, names: list[str], what: str, path: Path) -> tuple[np.ndarray, np.ndarray]:
    """JointState messages -> (positions, velocities) (T, len(names)) in ``names`` order (velocity NaN if absent)."""
    pos, vel = np.empty((len(msgs), len(names))), np.full((len(msgs), len(names)), np.nan)
    for k, (_t, msg) in enumerate(msgs):
        idx = {n: i for i, n in enumerate(msg.name)}
        missing = [n for n in names if n not in idx]
        if missing:
            raise BagError(f"{path}: {what} lacks joints {', '.join(missing[:3])}")
        order = [idx[n] for n in names]
        pos[k] = np.asarray(msg.position)[order]
        if len(msg.velocity):
            vel[k] = np.asarray(msg.velocity)[order]
    return pos, vel


def latest_at(stamps: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Index of the latest of ``stamps`` at or before each of ``at`` (clamped to 0)."""
    return np.clip(np.searchsorted(stamps, at, side="right") - 1, 0, None)


def read_demo(path: Path, hand: HandModel, observer: Observer, codec: ActionCodec) -> DemoEpisode:
    """A bag's steps with observations recomputed by ``observer`` from the recorded joint states + object pose.

    The object's velocity (not in /object/pose) comes from /sim/state when the bag has it, else from the
    difference of consecutive poses. A bag without /sim/initial_state starts from its first /sim/state."""
    m = hand.model
    nstate = mujoco.mj_stateSize(m, FULL_STATE)
    acts = read_topic_arrays(path, ACTIONS_TOPIC)
    joints = read_topic_arrays(path, JOINTS_TOPIC)
    poses = read_topic_arrays(path, OBJECT_TOPIC)
    states = read_topic_arrays(path, STATE_TOPIC) if has_topic(path, STATE_TOPIC) else []
    init = read_topic_arrays(path, INITIAL_STATE_TOPIC) if has_topic(path, INITIAL_STATE_TOPIC) else []
    if not acts or not joints or not poses:
        raise BagError(f"{path}: needs {ACTIONS_TOPIC}, {JOINTS_TOPIC} and {OBJECT_TOPIC}")
    first = init[0][1] if init else (states[0][1] if states else None)
    if first is None:
        raise BagError(f"{path}: no {INITIAL_STATE_TOPIC} or {STATE_TOPIC}: the episode's start state is unknown")
    initial = np.asarray(first.data, float)
    if initial.size != nstate + hand.n_act:
        raise BagError(
            f"{path}: {INITIAL_STATE_TOPIC} has {initial.size} values, this hand needs {nstate + hand.n_act}"
        )
    names = hand.actuator_names
    targets, _ = joint_arrays(acts, names, ACTIONS_TOPIC, path)
    act_t = np.array([t for t, _ in acts])
    q, qd = joint_arrays(joints, names, JOINTS_TOPIC, path)
    jk = latest_at(np.array([t for t, _ in joints]), act_t)
    pk = latest_at(np.array([t for t, _ in poses]), act_t)
    obj = np.array(
        [
            [p.pose.position.x, p.pose.position.y, p.pose.position.z]
            + [p.pose.orientation.w, p.pose.orientation.x, p.pose.orientation.y, p.pose.orientation.z]
            for _, p in poses
        ]
    )[pk]
    rate = 1e9 / float(np.median(np.diff(act_t))) if len(act_t) > 1 else 30.0
    sk = latest_at(np.array([t for t, _ in states]), act_t) if states else None
    d = mujoco.MjData(m)
    mujoco.mj_setState(m, d, initial[:nstate], FULL_STATE)
    obs = [observer(d)]
    oq, ov = hand.object_qposadr, m.jnt_dofadr[m.body_jntadr[hand.object_body]]
    for k in range(len(acts)):
        prev = d.qpos.copy()
        d.qpos[hand.act_qposadr] = q[jk[k]]
        d.qvel[hand.act_dofadr] = np.nan_to_num(qd[jk[k]])
        d.qpos[oq : oq + 7] = obj[k]
        if sk is not None:
            full = np.asarray(states[sk[k]][1].data, float)[:nstate]
            d.qvel[ov : ov + 6] = full[1 + m.nq + ov : 1 + m.nq + ov + 6]  # FULLPHYSICS: time, qpos, qvel, ...
        else:
            v = np.empty(m.nv)
            mujoco.mj_differentiatePos(m, v, 1.0 / rate, prev, d.qpos)
            d.qvel[ov : ov + 6] = v[ov : ov + 6]
        obs.append(observer(d))
    return DemoEpisode(
        path=path,
        success=bag_success(path),
        rate_hz=rate,
        initial_state=initial,
        observations=np.array(obs),
        actions=codec.encode_sequence(targets, initial[nstate:]),
        targets=targets,
        joint_positions=q[jk],
        object_z=obj[:, 2],
    )


def has_topic(path: Path, topic: str) -> bool:
    try:
        read_topic_arrays(path, topic)
    except BagError:
        return False
    return True


def build_dataset(
    paths: list[str | Path],
    out: str | Path,
    env_config: GraspEnvConfig | None = None,
    include_failed: bool = False,
    dataset_id: str = DATASET_ID,
    overwrite: bool = False,
    progress: bool = True,
) -> BuildResult:
    """Bags -> a Minari dataset ``dataset_id`` under ``out`` (``MINARI_DATASETS_PATH``) + ``initial_states.npy``."""
    t0 = time.perf_counter()
    cfg = env_config or GraspEnvConfig()
    hand = HandModel(cfg.hand, load_scene(cfg.scene).scene)
    observer = Observer(hand, cfg.observation)
    codec = ActionCodec(hand, cfg.global_action, cfg.max_base_step)
    out = Path(out)
    target = out / dataset_id
    if target.exists():
        if not overwrite:
            raise FileExistsError(f"demos build: {target} exists (pass --overwrite to replace it)")
        shutil.rmtree(target)
    episodes, skipped = [], []
    for p in tqdm(find_bags(paths), desc="demos build", unit="bag", disable=not progress):
        try:
            ep = read_demo(p, hand, observer, codec)
        except BagError as e:
            skipped.append(f"{p}: {e}")
            continue
        if not include_failed and not ep.success:
            skipped.append(f"{p}: not successful ({'no success flag' if ep.success is None else 'success false'})")
            continue
        episodes.append(ep)
    if not episodes:
        raise ValueError(f"demos build: no usable episode ({len(skipped)} skipped: {'; '.join(skipped[:3])})")
    rates = np.array([e.rate_hz for e in episodes])
    if np.ptp(rates) > 0.01 * rates.mean():
        raise ValueError(f"demos build: the bags' control rates differ ({rates.min():.2f}..{rates.max():.2f} Hz)")
    buffers = []
    for i, ep in enumerate(episodes):
        t = len(ep.actions)
        lift = np.maximum(ep.object_z - ep.object_z[0], 0.0) if t else np.zeros(0)
        buffers.append(
            EpisodeBuffer(
                id=i,
                observations=ep.observations,
                actions=ep.actions,
                rewards=list(lift),
                terminations=[False] * t,
                truncations=[False] * (t - 1) + [True],
            )
        )
    kwargs = {
        "hand": cfg.hand,
        "scene": cfg.scene,
        "control_hz": float(rates.mean()),
        "max_steps": cfg.max_steps,
        "global_action": cfg.global_action,
        "max_base_step": tuple(cfg.max_base_step),
        "observation": asdict(cfg.observation),
    }
    spec = gym.spec(ENV_ID)
    spec = gym.envs.registration.EnvSpec(spec.id, spec.entry_point, kwargs=kwargs)
    env = GraspEnv(replace(cfg, control_hz=float(rates.mean())))
    with minari_root(out), warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=UserWarning, module="minari")  # author, permalink, eval_env unset
        minari.create_dataset_from_buffers(
            dataset_id,
            buffers,
            env=spec,
            observation_space=env.observation_space,
            action_space=env.action_space,
            algorithm_name="Hybrid PSO retargeting of synthetic operators (hand-retarget demos collect)",
            description="grasp-and-lift demonstrations: observation gail_policy.observation.Observer, actions "
            "gail_policy.env.ActionCodec (docs/imitation.md)",
        )
    np.save(out / INITIAL_STATES_FILE, np.stack([e.initial_state for e in episodes]))
    (out / BUILD_INDEX).write_text(
        json.dumps(
            {
                "dataset_id": dataset_id,
                "bags": [str(e.path) for e in episodes],
                "steps": [len(e.actions) for e in episodes],
                "env_kwargs": kwargs,
                "skipped": skipped,
            },
            indent=1,
        )
    )
    steps = sum(len(e.actions) for e in episodes)
    return BuildResult(out, dataset_id, len(episodes), steps, skipped, time.perf_counter() - t0)


@contextlib.contextmanager
def minari_root(out: Path):
    """Minari's datasets root (``MINARI_DATASETS_PATH``) set to ``out`` while inside."""
    prev = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(Path(out).resolve())
    try:
        yield
    finally:
        if prev is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = prev
