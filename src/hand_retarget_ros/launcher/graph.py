"""The live graph as one table (docs/live_graph.md): every node the launcher can start, what it runs, the
parameters it gets from the teleop options, when it starts and stops, and what it contributes to a recording.

Everything else in the launcher (process supervision, readiness checks, the recorder's topic list, the CLI's
``--param NODE:...`` check) reads :data:`GRAPH`; ``launch/teleop.launch.py`` and setup.py's console_scripts
are tested against it (test/test_packaging.py).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hand_retarget_ros import topics as topic_names
from hand_retarget_ros.launcher.options import CAMERA_SOURCES, SOURCES, TELEOP_SOURCES, TeleopOptions

# relative names: they resolve in the run's namespace (--namespace); in a bag, with a leading "/"
# (bags.typestore.bag_topic_name)
GT_TOPIC = topic_names.SKELETON_GT
SKELETON_TOPIC = topic_names.SKELETON
ACTIONS_TOPIC = topic_names.ACTIONS
DEPTH_TOPIC = topic_names.DEPTH_IMAGE
STATE_TOPIC = topic_names.SIM_STATE


@dataclass(frozen=True)
class RunInputs:
    """What a node's parameters are built from: the options, and what the launcher prepared for the run."""

    opts: TeleopOptions
    source: str  # the resolved --source
    scene_yaml: str | None  # a scene file written for --object, else None (the nodes' default scene)
    bag: str | None  # the skeleton bag the player plays (given or synthesised)
    output_dir: Path  # the recorder's, absolute


@dataclass(frozen=True)
class NodeSpec:
    """One node of the live graph."""

    name: str  # node name = console_scripts entry = launch file executable
    module: str  # ``python -m`` module
    params: Callable[[RunInputs], dict[str, Any]]  # the options -> ``-p`` overrides of the params file
    start: int  # start order (lowest first); stream nodes start last, once the rest is connected
    stop: int  # stop order (lowest first): the stream first, the sim last
    sources: frozenset[str] = frozenset(SOURCES)  # the --source values it runs with
    stream: bool = False  # feeds the graph: its exit code 0 is the normal end of a finite stream
    with_record: bool = False  # runs only with --record
    with_foxglove: bool = False  # runs only with --foxglove
    inputs: tuple[str, ...] = ()  # topics it must be subscribed to before the stream starts
    recorded: tuple[str, ...] = ()  # the topics it publishes that a recording keeps

    @property
    def executable(self) -> str:
        return self.name

    @property
    def params_file(self) -> str:
        """Its parameters file, under the package's config/."""
        return f"{self.name}.yaml"

    def runs(self, source: str, record: bool, foxglove: bool = False) -> bool:
        return source in self.sources and (record or not self.with_record) and (foxglove or not self.with_foxglove)


@dataclass(frozen=True)
class Graph:
    """The table: :data:`GRAPH`."""

    nodes: tuple[NodeSpec, ...]

    def __iter__(self) -> Iterator[NodeSpec]:
        return iter(self.nodes)

    def __getitem__(self, name: str) -> NodeSpec:
        for n in self.nodes:
            if n.name == name:
                return n
        raise KeyError(name)

    def __contains__(self, name: object) -> bool:
        return any(n.name == name for n in self.nodes)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(n.name for n in self.nodes)

    def for_run(self, source: str, record: bool, foxglove: bool = False) -> tuple[NodeSpec, ...]:
        """The nodes a run with ``source`` (and ``--record``, ``--foxglove``) starts, in start order."""
        return tuple(sorted((n for n in self.nodes if n.runs(source, record, foxglove)), key=lambda n: n.start))

    def stop_order(self) -> tuple[str, ...]:
        return tuple(n.name for n in sorted(self.nodes, key=lambda n: n.stop))

    def recorded_topics(self, source: str) -> tuple[str, ...]:
        """What the recorder of a run with ``source`` records (stop order; the ground truth only where the
        synthetic camera publishes it)."""
        topics = [
            t
            for name in self.stop_order()
            for t in self[name].recorded
            if self[name].runs(source, True) and (t != GT_TOPIC or source == "synthetic")
        ]
        return tuple(dict.fromkeys(topics))


def _scene_params(r: RunInputs) -> dict[str, Any]:
    return {"scene_yaml": r.scene_yaml} if r.scene_yaml else {}


def _model_params(r: RunInputs) -> dict[str, Any]:
    """The scene, and the hand the sim and the retarget node model (``--hand``)."""
    return {**_scene_params(r), **({"hand_yaml": r.opts.hand} if r.opts.hand else {})}


def _retarget_params(r: RunInputs) -> dict[str, Any]:
    p = _model_params(r)
    if r.opts.method:
        p["method"] = r.opts.method
    if r.opts.eval_mode:
        p["eval_mode"] = r.opts.eval_mode
    return p


def _recorder_params(r: RunInputs) -> dict[str, Any]:
    o = r.opts
    rate = f"{o.rate:g} Hz" if o.rate else "default rate"
    info = {
        "source": r.source,
        "operator": f"policy {o.checkpoint or 'shipped'} seed {o.seed} sigma {o.sigma:g}"
        if r.source == "policy"
        else f"bag {o.bag}"
        if o.bag
        else f"input {o.input}"
        if o.input
        else "realsense"
        if r.source == "realsense"
        else f"synthetic seed {o.seed} noise {o.noise} {rate}",
    }
    if o.object:
        info["object"] = o.object
    p: dict[str, Any] = {"output_dir": str(r.output_dir), "episode_info": json.dumps(info)}
    if r.source in ("synthetic", "policy"):  # config/recorder_node.yaml's topics plus the ground truth / no skeleton
        p["topics"] = list(GRAPH.recorded_topics(r.source))
    if o.record_depth:
        p["record_depth"] = True
    return p


def _player_params(r: RunInputs) -> dict[str, Any]:
    return {"bag": str(r.bag), **({"loop": True} if r.opts.loop else {})}


def _camera_params(r: RunInputs) -> dict[str, Any]:
    o = r.opts
    p = _scene_params(r)
    p["source"] = r.source
    if o.rate:
        p["rate_hz"] = float(o.rate)
    if r.source == "synthetic":
        p["seed"] = int(o.seed)
        if o.noise == "none":
            p["noise_scale"] = 0.0
    if r.source == "file" and o.input:
        p["input_path"] = str(Path(o.input).resolve())  # the nodes run in the log directory
    if o.loop:  # synthetic: each pass the next seed (camera_node loop_seed_step)
        p["loop"] = True
    return p


def _no_params(r: RunInputs) -> dict[str, Any]:
    return {}


def _foxglove_params(r: RunInputs) -> dict[str, Any]:
    return {"address": r.opts.foxglove} if r.opts.foxglove else {}


def _policy_params(r: RunInputs) -> dict[str, Any]:
    """The model, the checkpoint; it waits for the launcher's ~/start (after the first episode's start state)."""
    p = {**_model_params(r), "autostart": False}
    if r.opts.checkpoint:
        p["checkpoint"] = str(Path(r.opts.checkpoint).resolve())  # the nodes run in the log directory
    return p


GRAPH = Graph(
    (
        NodeSpec(
            "sim_node",
            "hand_retarget_ros.ros.nodes.sim_node",
            _model_params,
            start=0,
            stop=7,
            inputs=(ACTIONS_TOPIC,),
            recorded=(
                topic_names.JOINT_STATES,
                topic_names.KEYPOINTS,
                topic_names.OBJECT_POSE,
                topic_names.CONTACT_DISTANCES,
                STATE_TOPIC,  # the episode's start state (gail_policy.demos reproduces episodes from it)
            ),
        ),
        NodeSpec(
            "retarget_node",
            "hand_retarget_ros.ros.nodes.retarget_node",
            _retarget_params,
            start=2,
            stop=4,
            sources=TELEOP_SOURCES,
            inputs=(SKELETON_TOPIC,),
            recorded=(ACTIONS_TOPIC,),
        ),
        # inputs: its recorded topics, GRAPH.recorded_topics (they depend on the source)
        NodeSpec(
            "recorder_node",
            "hand_retarget_ros.ros.nodes.recorder_node",
            _recorder_params,
            start=1,
            stop=5,
            with_record=True,
        ),
        NodeSpec(
            "skeleton_player",
            "hand_retarget_ros.ros.nodes.skeleton_player",
            _player_params,
            start=5,
            stop=0,
            sources=frozenset({"skeleton"}),
            stream=True,
            recorded=(SKELETON_TOPIC,),
        ),
        NodeSpec(
            "camera_node",
            "hand_pose_estimator.nodes.camera_node",
            _camera_params,
            start=5,
            stop=1,
            sources=CAMERA_SOURCES,
            stream=True,
            recorded=(GT_TOPIC,),
        ),
        NodeSpec(
            "hpe_node",
            "hand_pose_estimator.nodes.hpe_node",
            _no_params,
            start=3,
            stop=3,
            sources=CAMERA_SOURCES,
            inputs=(DEPTH_TOPIC,),
            recorded=(SKELETON_TOPIC,),
        ),
        # the grasp policy in place of camera / HPE / retargeting (launch file policy:=true); the stream of
        # --source policy, whose episodes the launcher starts (launcher.policy_episodes, docs/imitation.md)
        NodeSpec(
            "policy_node",
            "gail_policy.nodes.policy_node",
            _policy_params,
            start=6,
            stop=2,
            sources=frozenset({"policy"}),
            stream=True,
            inputs=(STATE_TOPIC,),
            recorded=(ACTIONS_TOPIC,),
        ),
        # the live view in the Foxglove app (--foxglove [HOST:]PORT): it only listens; up before the stream, so
        # that it shows the first frame, and stopped just before the sim
        NodeSpec(
            "foxglove_node",
            "hand_retarget_ros.ros.nodes.foxglove_node",
            _foxglove_params,
            start=4,
            stop=6,
            with_foxglove=True,
        ),
    )
)
