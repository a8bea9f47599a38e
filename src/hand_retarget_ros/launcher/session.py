"""One launcher run: start the graph of :data:`~hand_retarget_ros.launcher.graph.GRAPH` for the options'
source, wait until it is connected, stream, stop in order, and collect what the monitor saw.

The sources:

* ``synthetic`` (the default): ``hpe_node``, then ``camera_node`` rendering the synthetic operator (seed
  ``seed``) with the depth sensor noise model; the camera also publishes the ground truth
  (``/hand_pose/skeleton_gt``), which the monitor compares with the HPE's ``/hand_pose/skeleton`` by stamp
  (and the recorder records, for the bag's analysis). The closed loop camera -> HPE -> retarget -> sim.
* ``file`` (``input``: a PNG folder or a bag with depth images) or ``realsense``: ``hpe_node`` +
  ``camera_node`` with that source (no ground truth).
* ``skeleton`` (implied by ``bag``): ``skeleton_player`` playing ``bag`` or a freshly synthesised
  operator bag (the ``synth`` code with the ``noise`` model on the ground-truth skeleton, written to a
  temporary directory); no camera, no HPE.
* ``policy``: ``policy_node`` (the grasp policy ``checkpoint``) drives the sim, no retargeting; the launcher runs
  ``episodes`` episodes, each from a start state on ``/sim/initial_state``
  (:class:`~hand_retarget_ros.launcher.policy_episodes.PolicyEpisodes`: ``seed``, ``sigma``) for the checkpoint
  environment's episode length of simulated time, scored like ``GraspEnv`` (``episode_metrics``).

Ctrl-C (:meth:`Teleop.request_stop`), ``duration`` or the end of the stream stops the children in the
graph's stop order -- stream, HPE, retarget, recorder, sim. ``loop``: the stream starts again at its end (a new
episode per pass), so only ``duration`` or Ctrl-C end the run.

A node that exits during start-up, or during the run, stops the run with an error -- except the recorder once
the stream runs: the teleoperation goes on, the launcher says so on stdout and restarts it (at most
:data:`RECORDER_RESTARTS` times; the bag it left is recoverable with ``hand-retarget bag recover``). Its disk
faults (it keeps running through them) come to the status line and the summary through its ``/diagnostics``.
"""

from __future__ import annotations

import os
import re
import sys
import tempfile
import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from hand_pose_estimator.noise_registry import make_noise
from hand_pose_estimator.operator.synth_bag import scene_for_object, synthesize, write_synth_bag
from hand_pose_estimator.operator.synthetic_operator import OperatorConfig
from hand_retarget_ros import topics
from hand_retarget_ros.config import DEFAULT_HAND, DEFAULT_SCENE, ConfigError, find_config, load_scene
from hand_retarget_ros.episodes.metrics import episode_metrics
from hand_retarget_ros.launcher.graph import GRAPH, RunInputs
from hand_retarget_ros.launcher.monitor import Monitor
from hand_retarget_ros.launcher.options import SOURCES, TeleopError, TeleopOptions
from hand_retarget_ros.launcher.processes import (
    Processes,
    config_dir,
    normalize_namespace,
    pick_domain_id,
    pinned,
    ros_env,
)
from hand_retarget_ros.launcher.scene_files import write_object_scene
from hand_retarget_ros.model.hand_model import HandMapping
from hand_retarget_ros.viz.foxglove_scene import app_url, parse_address

#: a normalised namespace (``normalize_namespace``): ``/token[/token...]``
NAMESPACE_RE = re.compile(r"(/[A-Za-z_][A-Za-z0-9_]*)+")
#: the recorder is restarted this often at most when it exits during a run
RECORDER_RESTARTS = 3
RECORDER = "recorder_node"


class Teleop:
    """Start the graph, stream, stop; ``run()`` returns the summary dict (see ``hand-retarget teleop``)."""

    def __init__(self, opts: TeleopOptions) -> None:
        self.opts = opts
        self.source = opts.resolved_source()
        if self.source not in SOURCES:
            raise TeleopError(f"source must be one of {', '.join(SOURCES)}, got {self.source!r}")
        if opts.bag and self.source != "skeleton":
            raise TeleopError(f"--bag plays a skeleton bag (source skeleton), not with source {self.source}")
        if (self.source == "file") != bool(opts.input):
            raise TeleopError(
                "source file needs --input (a PNG folder or a bag of depth images)"
                if self.source == "file"
                else "--input is for source file"
            )
        try:
            make_noise(opts.noise)
        except ValueError as e:
            raise TeleopError(f"--noise: {e}") from None
        self.policy_episodes: Any = None  # source policy: launcher.policy_episodes.PolicyEpisodes
        if self.source == "policy":
            self._load_policy_episodes()
        elif opts.checkpoint or opts.sigma or opts.episode_s is not None or opts.episodes != 1:
            raise TeleopError("--episodes, --checkpoint, --sigma and --episode-s are for source policy")
        if opts.hand:
            try:
                HandMapping.from_yaml(find_config(opts.hand))
            except (FileNotFoundError, ConfigError) as e:
                raise TeleopError(f"--hand: {e}") from None
            if Path(opts.hand).is_file():  # the nodes run in the log directory
                self.opts = opts = replace(opts, hand=str(Path(opts.hand).resolve()))
        #: --foxglove: the Foxglove app URL that shows this run (foxglove_node serves it)
        self.foxglove_url: str | None = None
        if opts.foxglove:
            try:
                host, port = parse_address(opts.foxglove)
            except ValueError as e:
                raise TeleopError(f"--foxglove: {e}") from None
            if port == 0:
                raise TeleopError("--foxglove: give a port (1..65535), e.g. --foxglove 8765")
            self.foxglove_url = app_url(host, port)
            self.opts = opts = replace(opts, foxglove=f"{host}:{port}")
        #: the nodes of this run, in start order; the one that feeds the graph
        self.nodes = GRAPH.for_run(self.source, opts.record, bool(opts.foxglove))
        self.stream = next(n.name for n in self.nodes if n.stream)
        self.cfg = config_dir()
        self.domain_id = opts.domain_id if opts.domain_id is not None else pick_domain_id()
        self._tmp = tempfile.TemporaryDirectory(prefix="hand_retarget_teleop_")
        self.tmp = Path(self._tmp.name)
        self.log_dir = Path(opts.log_dir) if opts.log_dir else self.tmp / "logs"
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.output_dir = Path(opts.output_dir).resolve()
        self.env = ros_env(self.domain_id, self.cfg)
        # the monitor runs in this process: same discovery range and (read once per process) DDS profile
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        for key in ("FASTRTPS_DEFAULT_PROFILES_FILE", "AMENT_PREFIX_PATH"):
            if key in self.env:
                os.environ.setdefault(key, self.env[key])
        self.namespace = normalize_namespace(opts.namespace)
        if self.namespace and not NAMESPACE_RE.fullmatch(self.namespace):
            raise TeleopError(
                f"--namespace: {opts.namespace!r} is not a ROS namespace (tokens of letters, digits and '_', "
                "not starting with a digit, separated by '/')"
            )
        self.procs = Processes(self.cfg, self.env, self.log_dir, self.namespace)
        self.monitor: Monitor | None = None
        self.scene_yaml: str | None = None
        self.bag: str | None = opts.bag
        self._stop = threading.Event()
        self.stop_reason = ""
        self.exit_codes: dict[str, int | None] = {}
        self._line_len = 0
        self._streaming = False  # the stream has started: a recorder exit no longer stops the run
        self.recorder_exits: list[dict[str, Any]] = []  # the recorder's exits during the run

    def _load_policy_episodes(self) -> None:
        # heavy: torch (the checkpoint), only for the policy source
        from hand_retarget_ros.launcher.policy_episodes import PolicyEpisodes

        o = self.opts
        if o.episodes < 1:
            raise TeleopError(f"--episodes must be >= 1, got {o.episodes}")
        if o.episode_s is not None and not o.episode_s > 0:
            raise TeleopError(f"--episode-s must be > 0, got {o.episode_s}")
        try:
            self.policy_episodes = PolicyEpisodes(o.checkpoint, o.seed, o.sigma)
        except ValueError as e:  # CheckpointError included: one line naming the file
            raise TeleopError(str(e)) from None
        self.episode_s = o.episode_s or self.policy_episodes.seconds
        self.episode_results: list[dict[str, Any]] = []

    def request_stop(self, reason: str = "Ctrl-C") -> None:
        self.stop_reason = self.stop_reason or reason
        self._stop.set()

    # -- set-up ------------------------------------------------------------------------------

    def _synth(self) -> None:
        """The synthetic operator's bag (``hand-retarget synth`` with the chosen noise model)."""
        s = load_scene(self.scene_yaml or DEFAULT_SCENE)
        scene = s.scene if self.opts.object is None else scene_for_object(s.scene, self.opts.object)
        res = synthesize(
            self.opts.hand or DEFAULT_HAND,
            scene,
            OperatorConfig(seed=self.opts.seed, rate_hz=self.opts.rate or 60.0),
            make_noise(self.opts.noise),
            s.camera,
        )
        path = self.tmp / f"operator_seed{self.opts.seed}.mcap"
        write_synth_bag(path, res, s.camera, s.camera_frame_id)
        self.bag = str(path)

    def node_params(self, node: str) -> dict[str, Any]:
        """The ``-p`` overrides ``node`` starts with: the graph table's from the options, then ``opts.params``."""
        inputs = RunInputs(self.opts, self.source, self.scene_yaml, self.bag, self.output_dir)
        return {**GRAPH[node].params(inputs), **self.opts.params.get(node, {})}

    def _wait_ready(self) -> None:
        """Until the nodes before the stream exist and are wired: sim <- actions, retarget <- skeleton, the
        HPE <- depth when a camera feeds the graph, the recorder <- everything it records."""
        assert self.monitor is not None
        t0 = time.monotonic()
        waiting = [n for n in self.nodes if not n.stream]
        want_nodes = {n.name for n in waiting}
        wiring = [
            (t, n.name)
            for n in waiting
            for t in (GRAPH.recorded_topics(self.source) if n.name == "recorder_node" else n.inputs)
        ]
        while True:
            self._check_children()
            if self._stop.is_set():
                raise KeyboardInterrupt
            m = self.monitor
            if want_nodes <= m.node_names() and all(name in m.subscribers_of(t) for t, name in wiring):
                return
            if time.monotonic() - t0 > self.opts.startup_timeout:
                missing = sorted(want_nodes - m.node_names())
                raise TeleopError(
                    f"the graph did not come up within {self.opts.startup_timeout:g} s"
                    + (f" (missing nodes: {', '.join(missing)})" if missing else " (not connected)")
                    + f"; logs in {self.log_dir}"
                )
            m.spin_for(0.1)

    def _check_children(self) -> None:
        c = self.procs.failed()
        if c is not None and c.name == RECORDER and self._streaming:
            self._recorder_exited(c)
            c = self.procs.failed(ignore=(RECORDER,))
        if c is not None:
            raise TeleopError(f"{c.name} exited with code {c.proc.returncode}; the end of {c.log}:\n{c.tail()}")

    def _recorder_exited(self, c: Any) -> None:
        """The recorder exited mid-run: report it, restart it (RECORDER_RESTARTS at most); the run goes on."""
        if self.recorder_exits and self.recorder_exits[-1]["restarted"] is False:
            return  # reported already, not restarted
        restart = c.restarts < RECORDER_RESTARTS
        self.recorder_exits.append({"code": c.proc.returncode, "t": time.monotonic(), "restarted": restart})
        self._end_status()
        print(
            f"teleop: {RECORDER} exited with code {c.proc.returncode}; the teleoperation goes on"
            + (", restarting it" if restart else ", without recording")
            + f" (its last bag may need `hand-retarget bag recover`); the end of {c.log}:\n{c.tail(5)}",
            flush=True,
        )
        if restart:
            self.procs.restart(RECORDER)

    # -- run ---------------------------------------------------------------------------------

    def run(self) -> dict[str, Any]:
        o = self.opts
        before = set(self.output_dir.iterdir()) if self.output_dir.is_dir() else set()
        t_start = time.monotonic()
        error: str | None = None
        try:
            self.scene_yaml = write_object_scene(o.object, self.tmp)
            if self.source != "skeleton":
                if self.source == "file" and (o.input is None or not Path(o.input).exists()):
                    raise TeleopError(f"{o.input}: no such file or folder")
            elif self.bag is None:
                self._synth()
            elif not Path(self.bag).exists():
                raise TeleopError(f"{self.bag}: no such bag")
            else:
                self.bag = str(Path(self.bag).resolve())  # the nodes run in the log directory
            self.monitor = Monitor(self.domain_id, self.namespace)
            for node in self.nodes:
                if not node.stream:
                    self.procs.start(node, self.node_params(node.name))
            self._wait_ready()
            self.procs.start(GRAPH[self.stream], self.node_params(self.stream))
            self._streaming = True
            self.monitor.start_thread()
            if self.source == "policy":
                self._policy_run()
            else:
                self._stream()
        except KeyboardInterrupt:
            self.stop_reason = self.stop_reason or "Ctrl-C"
        except TeleopError as e:
            error = str(e)
        finally:
            self._end_status()
            self.exit_codes = self.procs.stop()
            live = self.monitor.live_metrics() if self.monitor else {}
            if self.monitor is not None:
                self.monitor.close()
        after = set(self.output_dir.iterdir()) if self.output_dir.is_dir() else set()
        bags = sorted(p for p in after - before if p.is_dir())
        return {
            "error": error,
            "stop_reason": self.stop_reason,
            "domain_id": self.domain_id,
            "source": self.source,
            "input_bag": self.bag if o.bag else None,
            "input": o.input,
            "synthetic": self.source in ("synthetic", "skeleton") and o.bag is None,
            "wall_s": time.monotonic() - t_start,
            "exit_codes": self.exit_codes,
            "logs": str(self.log_dir),
            "live": live,
            "bags": [str(b) for b in bags],
            "recorder_exits": [{k: v for k, v in e.items() if k != "t"} for e in self.recorder_exits],
            "policy": self._policy_summary() if self.source == "policy" else None,
        }

    # -- source policy -----------------------------------------------------------------------

    def _wait(self, what: str, ready: Any, timeout: float) -> Any:
        """Poll ``ready()`` until it returns something truthy (children and Ctrl-C checked); TeleopError on timeout."""
        end = time.monotonic() + timeout
        while not (value := ready()):
            self._check_children()
            if self._stop.is_set():
                raise KeyboardInterrupt
            if time.monotonic() > end:
                raise TeleopError(f"{what} within {timeout:g} s; logs in {self.log_dir}")
            time.sleep(0.01)
        return value

    def _policy_run(self) -> None:
        """The episodes: start state -> /sim/initial_state, the sim's new episode, the policy acting (~/start once),
        until the sim's time has advanced the episode length; each scored and printed (unless status is off)."""
        assert self.monitor is not None and self.policy_episodes is not None
        m, pe = self.monitor, self.policy_episodes
        self._wait(
            "policy_node did not come up",
            lambda: "policy_node" in m.node_names() and "policy_node" in m.subscribers_of(topics.SIM_STATE),
            self.opts.startup_timeout,
        )
        quiet = self.opts.status == "off"
        for k in range(self.opts.episodes):
            ep = pe.episode(k)
            with m.lock:
                known = set(m.episode_ns)
            m.publish_initial_state(ep.state)
            new = self._wait(
                "sim_node started no episode from /sim/initial_state",
                lambda known=known: next((v for v in m.episode_ns.copy() if v not in known), None),
                10.0,
            )
            start_ns = m.episode_ns[new]
            if k == 0:
                try:
                    m.trigger("policy_node/start")
                except RuntimeError as e:
                    raise TeleopError(f"policy_node: {e}") from None
            end_t = ep.t0 + self.episode_s - 0.5 * pe.physics_dt
            end_ns, _ = self._wait(
                f"episode {k + 1}: the sim did not advance {self.episode_s:g} s of simulated time",
                lambda t0_ns=start_ns, end_t=end_t: (s := m.sim_time_since(t0_ns)) is not None and s[1] >= end_t and s,
                3.0 * self.episode_s + 20.0,
            )
            z, contact = m.frames_between(start_ns - 1, end_ns)
            res = episode_metrics(z, ep.rest_z, contact, pe.metrics)
            res = {k_: res[k_] for k_ in ("frames", "interest_frames", "lifting_frames", "lifting_ratio", "success")}
            res.update(episode=k + 1, sim_episode=new, start=ep.start, max_lift=float(z.max() - ep.rest_z))
            self.episode_results.append(res)
            if not quiet:
                print(
                    f"episode {k + 1}/{self.opts.episodes} ({ep.start}, sigma {pe.sigma:g}, sim episode {new}): "
                    f"lifting ratio {res['lifting_ratio']:.3f} ({res['lifting_frames']}/{res['interest_frames']} "
                    f"of {res['frames']} frames), success {res['success']}, max lift {100 * res['max_lift']:.1f} cm",
                    flush=True,
                )
        try:
            m.trigger("policy_node/stop")
            if self.opts.record:  # the last bag ends with the episode, as the next start state ends the others
                m.trigger(topics.RECORDER_STOP)
        except RuntimeError as e:
            raise TeleopError(str(e)) from None
        self.stop_reason = f"{self.opts.episodes} episode{'s' if self.opts.episodes > 1 else ''}"

    def _policy_summary(self) -> dict[str, Any]:
        pe, res = self.policy_episodes, self.episode_results
        ok = sum(bool(r["success"]) for r in res)
        return {
            "checkpoint": str(pe.path),
            "stage": pe.stage,
            "seed": pe.seed,
            "sigma": pe.sigma,
            "episode_s": self.episode_s,
            "episodes": res,
            "successes": ok,
            "success_rate": ok / len(res) if res else float("nan"),
        }

    def _stream(self) -> None:
        assert self.monitor is not None
        o = self.opts
        tty = sys.stdout.isatty()
        mode = o.status if o.status != "auto" else ("line" if tty else "lines")
        t0 = time.monotonic()
        last_line = 0.0
        player_done: float | None = None
        self._line_len = 0
        while not self._stop.wait(0.1):
            now = time.monotonic()
            self._check_children()
            player = self.procs.children[self.stream].proc
            if player.poll() is not None and player_done is None:
                player_done = now
            if player_done is not None and now - player_done >= o.grace_s:
                self.stop_reason = "end of the bag" if self.stream == "skeleton_player" else "end of the camera stream"
                break
            if o.duration is not None:
                with self.monitor.lock:
                    first = self.monitor.stats.first_skeleton_t
                # the duration counts from the first skeleton (the player's start-up is not part of it)
                if (first is not None and now - first >= o.duration) or now - t0 >= o.duration + 20.0:
                    self.stop_reason = f"--duration {o.duration:g} s"
                    break
            if mode == "line" and now - last_line >= 0.25:
                text = self.monitor.status_line(now - t0)
                sys.stdout.write("\r" + text.ljust(self._line_len))
                sys.stdout.flush()
                self._line_len = len(text)
                last_line = now
            elif mode == "lines" and now - last_line >= 2.0:
                print(self.monitor.status_line(now - t0), flush=True)
                last_line = now
        if self._stop.is_set():
            self.stop_reason = self.stop_reason or "Ctrl-C"

    def _end_status(self) -> None:
        if self._line_len:
            sys.stdout.write("\n")
            sys.stdout.flush()
            self._line_len = 0

    def close(self) -> None:
        self._tmp.cleanup()


def run_live(opts: TeleopOptions) -> dict[str, Any]:
    """One run of the graph (start, stream, stop, clean up); the monitor's live metrics
    (:meth:`Monitor.live_metrics`) plus ``load`` (the 1-min load average at the end). Raises
    :class:`TeleopError` when the run failed. For benchmarks: no status line unless ``opts.status`` asks."""
    tele = Teleop(opts)
    try:
        with pinned(opts.cpus):
            summary = tele.run()
    finally:
        tele.close()
    if summary["error"]:
        raise TeleopError(summary["error"])
    return {**summary["live"], "load": os.getloadavg()[0]}
