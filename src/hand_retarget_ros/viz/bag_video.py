"""The side-by-side video of a recorded episode bag: the simulated hand and object rendered offscreen (MuJoCo,
MUJOCO_GL=egl) from the bag's recorded states -- no re-simulation -- beside the depth camera's view with the
estimated skeleton (:class:`~hand_retarget_ros.viz.episode_video.EpisodeVideo`), at the bag's rate (every n-th
state, at most
``max_fps``). ``hand-retarget bag video`` and ``hand-retarget teleop --pictures`` (``make demo``) write it.

What it reads (docs/contracts.md §2; each optional but the first or the second):

* ``/sim/state`` (the full physics state + ctrl, set into an MjData) -- or, in a bag without it (a replay's
  output bag), ``/hand_model/joint_states`` and ``/object/pose``: the scene panel, one video frame per state;
* ``/camera/depth/image_raw`` (+ ``camera_info``: the pinhole; default config/camera_intrinsics.yaml): the
  camera panel's background, the newest image received by the state's time;
* ``/hand_pose/skeleton``: the newest estimate received by then, drawn white; ``/hand_pose/skeleton_gt``: the
  ground truth of the image shown (same stamp), green;
* ``/hand_model/contact_distances``: the lifting state in the scene panel's text; ``/episode/metadata``: the
  object's rest height (else the first recorded one).

Times are the bag's log times (receipt at the recorder); skeletons are matched to images and truths by stamp.
The video spans the skeleton stream (from ``lead_s`` before its first message to ``tail_s`` after its last): the
idle start-up and shutdown of a live recording are left out.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from tqdm import tqdm

from hand_retarget_ros import topics as topic_names
from hand_retarget_ros.bags.depth_image import depth_image_to_mm
from hand_retarget_ros.bags.read import read_topics
from hand_retarget_ros.bags.typestore import NUM_JOINTS, BagError
from hand_retarget_ros.config import DEFAULT_HAND, DEFAULT_INTRINSICS
from hand_retarget_ros.episodes.metadata import read_episode_metadata
from hand_retarget_ros.episodes.metrics import MetricsConfig, lifting_mask
from hand_retarget_ros.model.hand_model import HandModel
from hand_retarget_ros.model.intrinsics import Intrinsics
from hand_retarget_ros.model.scene import SceneConfig
from hand_retarget_ros.model.sim import FULL_STATE
from hand_retarget_ros.model.skeleton import WORLD_FRAMES, CameraExtrinsics
from hand_retarget_ros.viz.episode_video import PANEL_SIZE, EpisodeVideo

SIM_STATE_TOPIC = topic_names.bag(topic_names.SIM_STATE)
JOINT_STATES_TOPIC = topic_names.bag(topic_names.JOINT_STATES)
OBJECT_TOPIC = topic_names.bag(topic_names.OBJECT_POSE)
CONTACT_TOPIC = topic_names.bag(topic_names.CONTACT_DISTANCES)
SKELETON_TOPIC = topic_names.bag(topic_names.SKELETON)
GT_TOPIC = topic_names.bag(topic_names.SKELETON_GT)
DEPTH_TOPIC = topic_names.bag(topic_names.DEPTH_IMAGE)
CAMERA_INFO_TOPIC = topic_names.bag(topic_names.DEPTH_INFO)
#: what :func:`write_bag_video` reads
VIDEO_TOPICS = (
    SIM_STATE_TOPIC,
    JOINT_STATES_TOPIC,
    OBJECT_TOPIC,
    CONTACT_TOPIC,
    SKELETON_TOPIC,
    GT_TOPIC,
    DEPTH_TOPIC,
    CAMERA_INFO_TOPIC,
)
_NS = 1_000_000_000


@dataclass
class BagVideoOptions:
    """How :func:`write_bag_video` renders: the hand and scene the bag was recorded with, the camera pose (a
    skeleton in ``world`` is drawn through it), the panel size, the frame rate cap."""

    hand: str = DEFAULT_HAND
    scene: SceneConfig = field(default_factory=SceneConfig)
    camera: CameraExtrinsics = field(default_factory=CameraExtrinsics)
    pinhole: Intrinsics | None = None  # None: the bag's camera_info, else config/camera_intrinsics.yaml
    size: tuple[int, int] = PANEL_SIZE  # one panel (width, height); the video is twice as wide
    max_fps: float = 30.0  # every n-th state, n = round(state rate / max_fps) (at least 1)
    # the states from lead_s before the first skeleton to tail_s after the last (the idle start-up and the shutdown
    # left out); None: all of them (so too in a bag without skeletons)
    lead_s: float | None = 0.5
    tail_s: float | None = 1.5
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    progress: bool = True


@dataclass
class BagVideoResult:
    """What :func:`write_bag_video` wrote."""

    path: Path
    frames: int
    fps: float
    frame_size: tuple[int, int]  # (width, height) of a video frame
    states_from: str  # SIM_STATE_TOPIC, or JOINT_STATES_TOPIC (+ OBJECT_TOPIC)
    depth_images: int  # images in the bag (0: the camera panel is a dark canvas)
    skeletons: int


def stamp_ns(header: Any) -> int:
    """A ``std_msgs/Header``'s stamp in ns."""
    return int(header.stamp.sec) * _NS + int(header.stamp.nanosec)


def pose_array_points(msg: Any) -> np.ndarray | None:
    """(21, 3) joints of a skeleton ``PoseArray``; ``None`` for "no hand" or a malformed one."""
    if len(msg.poses) != NUM_JOINTS:
        return None
    pts = np.array([(p.position.x, p.position.y, p.position.z) for p in msg.poses], float)
    return pts if np.isfinite(pts).all() else None


@dataclass
class Skeletons:
    """A skeleton topic: receipt times, stamps, joints in the camera's optical frame (``None``: no hand)."""

    log_ns: np.ndarray
    stamps: np.ndarray
    joints: list[np.ndarray | None]

    @classmethod
    def read(cls, msgs: list[tuple[int, Any]], camera: CameraExtrinsics) -> Skeletons:
        joints = []
        for _, m in msgs:
            x = pose_array_points(m)
            if x is not None and m.header.frame_id in WORLD_FRAMES:
                x = camera.to_camera(x)
            joints.append(x)
        return cls(
            np.array([t for t, _ in msgs], np.int64),
            np.array([stamp_ns(m.header) or t for t, m in msgs], np.int64),
            joints,
        )

    def by_stamp(self) -> dict[int, np.ndarray | None]:
        return dict(zip(self.stamps.tolist(), self.joints))


def latest(log_ns: np.ndarray, t: int) -> int:
    """Index of the newest message received by ``t`` (-1: none yet)."""
    return int(np.searchsorted(log_ns, t, side="right")) - 1


def bag_object(bag: str | Path) -> str | None:
    """The object shape (sphere, cylinder, box) that the recorder wrote into the bag's episode metadata."""
    metas = read_episode_metadata(bag)
    return next((m["object"] for m in metas if isinstance(m.get("object"), str)), None)


def stop_metadata(bag: str | Path) -> dict[str, Any] | None:
    """The bag's last stop (or recovered) ``/episode/metadata`` record, if any."""
    metas = read_episode_metadata(bag)
    return next((m for m in reversed(metas) if m.get("phase") in ("stop", "recovered")), None)


def bag_rest_z(bag: str | Path) -> float | None:
    """The object's rest height that the recorder scored the episode with (its stop metadata), if any."""
    z = ((stop_metadata(bag) or {}).get("metrics") or {}).get("rest_z")
    return float(z) if isinstance(z, (int, float)) and np.isfinite(z) else None


class StateSetter:
    """Sets the bag's recorded states, one by index, into an MjData (``mj_setState`` or joint positions +
    object pose; then ``mj_forward``)."""

    def __init__(self, hand: HandModel, topics: dict[str, list[tuple[int, Any]]], bag: Path):
        self.hand, self.model = hand, hand.model
        self.data = mujoco.MjData(self.model)
        self.nstate = mujoco.mj_stateSize(self.model, FULL_STATE)
        if topics.get(SIM_STATE_TOPIC):
            self.source = SIM_STATE_TOPIC
            msgs = topics[SIM_STATE_TOPIC]
            want = self.nstate + hand.n_act
            sizes = {len(m.data) for _, m in msgs}
            if sizes != {want}:
                raise BagError(
                    f"{bag}: {SIM_STATE_TOPIC} has {sorted(sizes)} values a message, the hand "
                    f"{hand.mapping.name} in this scene {want} (state({self.nstate}),ctrl({hand.n_act})): "
                    "pass the bag's --hand"
                )
            self.states = [np.asarray(m.data, float) for _, m in msgs]
            self.log_ns = np.array([t for t, _ in msgs], np.int64)
            self.objects: list[tuple[np.ndarray, np.ndarray]] = []
        elif topics.get(JOINT_STATES_TOPIC):
            self.source = JOINT_STATES_TOPIC
            msgs = topics[JOINT_STATES_TOPIC]
            index = {n: i for i, n in enumerate(hand.actuator_names)}
            self.states = []
            for _, m in msgs:
                q = hand.neutral_actions.copy()
                for n, v in zip(m.name, m.position):
                    if n in index:
                        q[index[n]] = v
                self.states.append(q)
            self.log_ns = np.array([t for t, _ in msgs], np.int64)
            obj = topics.get(OBJECT_TOPIC, [])
            self.object_log_ns = np.array([t for t, _ in obj], np.int64)
            self.objects = [
                (
                    np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z]),
                    np.array([m.pose.orientation.w, m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z]),
                )
                for _, m in obj
            ]
        else:
            raise BagError(f"{bag}: neither {SIM_STATE_TOPIC} nor {JOINT_STATES_TOPIC}: no simulated hand to render")

    def __len__(self) -> int:
        return len(self.states)

    def set(self, k: int) -> mujoco.MjData:
        m, d = self.model, self.data
        if self.source == SIM_STATE_TOPIC:
            mujoco.mj_setState(m, d, self.states[k][: self.nstate], FULL_STATE)
        else:
            self.hand.set_actions_qpos(d.qpos, self.states[k])
            i = latest(self.object_log_ns, int(self.log_ns[k]))
            if self.objects:
                pos, quat = self.objects[max(i, 0)]
                a = self.hand.object_qposadr
                d.qpos[a : a + 3] = pos
                d.qpos[a + 3 : a + 7] = quat / (np.linalg.norm(quat) or 1.0)
        mujoco.mj_forward(m, d)
        return d

    def object_z(self) -> float:
        return float(self.data.qpos[self.hand.object_qposadr + 2])


def write_bag_video(bag: str | Path, out: str | Path, opts: BagVideoOptions | None = None) -> BagVideoResult:
    """Render ``bag``'s episode side by side (module docstring) into the mp4 ``out``.

    Raises:
        BagError: the bag cannot be read, has no simulated states, or states of another hand model.
        OSError: ``out`` cannot be written.
    """
    opts = opts or BagVideoOptions()
    bag = Path(bag)
    topics = read_topics(bag, VIDEO_TOPICS)
    hand = HandModel(opts.hand, opts.scene)
    states = StateSetter(hand, topics, bag)
    est = Skeletons.read(topics.get(SKELETON_TOPIC, []), opts.camera)
    first, stop = 0, len(states)
    if len(est.log_ns) and opts.lead_s is not None and opts.tail_s is not None:
        first = int(np.searchsorted(states.log_ns, est.log_ns[0] - int(opts.lead_s * _NS)))
        stop = int(np.searchsorted(states.log_ns, est.log_ns[-1] + int(opts.tail_s * _NS), side="right"))
        first, stop = min(first, len(states) - 1), max(stop, first + 1)
    diffs = np.diff(states.log_ns)
    diffs = diffs[diffs > 0]
    rate = _NS / float(np.median(diffs)) if diffs.size else opts.max_fps
    every = max(1, int(round(rate / opts.max_fps)))
    pinhole = opts.pinhole
    if pinhole is None:
        info = topics.get(CAMERA_INFO_TOPIC)
        if info:
            msg = info[0][1]
            pinhole = Intrinsics.from_k(msg.width, msg.height, msg.k)
        else:
            pinhole = Intrinsics.from_yaml(DEFAULT_INTRINSICS)
    depth = topics.get(DEPTH_TOPIC, [])
    depth_log = np.array([t for t, _ in depth], np.int64)
    depth_stamps = [stamp_ns(m.header) or t for t, m in depth]
    truth = Skeletons.read(topics.get(GT_TOPIC, []), opts.camera).by_stamp()
    contact_msgs = topics.get(CONTACT_TOPIC, [])
    contact_log = np.array([t for t, _ in contact_msgs], np.int64)
    contact = [np.asarray(m.data, float) for _, m in contact_msgs]

    states.set(0)
    rest_z = bag_rest_z(bag)
    rest_z = states.object_z() if rest_z is None else rest_z
    obj0 = states.data.qpos[hand.object_qposadr : hand.object_qposadr + 2]
    video = EpisodeVideo(
        out, hand.model, rate / every, 1, opts.size, camera_panel=pinhole, lookat=(*obj0, 0.14), distance=0.8
    )
    t0 = int(states.log_ns[0])
    panel_label = "HPE skeleton" if len(est.log_ns) else f"no {DEPTH_TOPIC} or {SKELETON_TOPIC} in the bag"
    decoded: dict[int, np.ndarray] = {}  # depth image index -> mm (consecutive frames often share one)
    try:
        for k in tqdm(range(first, stop, every), desc="video", unit="frame", disable=not opts.progress):
            t = int(states.log_ns[k])
            data = states.set(k)
            lift = states.object_z() - rest_z
            state = ""
            c = latest(contact_log, t)
            if c >= 0 and contact[c].size == 6:
                state = "  lifting" if lifting_mask(np.array([lift]), contact[c][None], opts.metrics)[0] else ""
            di = latest(depth_log, t)
            image = None
            if di >= 0:
                if di not in decoded:
                    decoded.clear()
                    decoded[di] = depth_image_to_mm(depth[di][1])
                image = decoded[di]
            si = latest(est.log_ns, t)
            skeleton = est.joints[si] if si >= 0 else None
            shown_stamp = depth_stamps[di] if di >= 0 else (int(est.stamps[si]) if si >= 0 else None)
            gt = truth.get(shown_stamp) if shown_stamp is not None else None
            own_gt = truth.get(int(est.stamps[si])) if si >= 0 else None
            err = (
                f"  HPE err {np.linalg.norm(skeleton - own_gt, axis=1).mean() * 1000:.1f} mm"
                if skeleton is not None and own_gt is not None
                else ""
            )
            video.add(
                data,
                f"t {(t - t0) / _NS:5.2f} s  object {100 * lift:+.1f} cm{state}",
                skeleton=skeleton,
                depth_mm=image,
                truth=gt,
                camera_text=(panel_label if image is None else "depth + HPE") + err,
            )
    finally:
        video.close()
    w, h = opts.size
    return BagVideoResult(Path(out), video.frames, rate / every, (2 * w, h), states.source, len(depth), len(est.log_ns))


def default_out(bag: str | Path, suffix: str) -> Path:
    """``<bag>.mp4`` / ``<bag>.png`` beside a bag directory or ``.mcap`` file (``suffix`` with its dot)."""
    p = Path(bag)
    return p.with_suffix(suffix) if p.suffix in (".mcap", ".db3") else p.parent / (p.name + suffix)
