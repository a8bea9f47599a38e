"""What a launcher run is asked to do: :class:`TeleopOptions` (the ``hand-retarget teleop`` flags as data),
the front ends it knows, and the one error type of the launcher."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

#: --source: camera_node's sources, the skeleton player, and the grasp policy (policy_node, episodes)
SOURCES = ("synthetic", "file", "realsense", "skeleton", "policy")
#: the sources whose stream is camera_node (-> hpe_node); 'skeleton' is the skeleton player's, 'policy' policy_node's
CAMERA_SOURCES = frozenset(s for s in SOURCES if s not in ("skeleton", "policy"))
#: the sources that retarget an operator's skeleton (retarget_node)
TELEOP_SOURCES = frozenset(s for s in SOURCES if s != "policy")


class TeleopError(Exception):
    """The graph could not be started or a node failed; the message says which and why."""


@dataclass
class TeleopOptions:
    source: str | None = None  # one of SOURCES; None = 'skeleton' with a bag, else 'synthetic'
    bag: str | None = None  # skeleton bag to play; None = synthesise one
    input: str | None = None  # source 'file': a PNG folder or a bag with depth images
    record_depth: bool = False  # the recorder also records the depth image and camera_info
    duration: float | None = None  # s of streaming; None = until the player ends
    record: bool = False
    method: str | None = None
    eval_mode: str | None = None
    params: dict[str, dict[str, Any]] = field(default_factory=dict)  # node -> overrides
    seed: int = 0
    object: str | None = None  # synth / scene object shape; None = the scene's
    hand: str | None = None  # hand-mapping YAML of the sim, retarget and recorder (and the skeleton operator); None =
    # config.DEFAULT_HAND. The synthetic depth camera always renders the default hand's human operator.
    noise: str = "hpe"  # skeleton: the skeleton noise spec (noise_registry.make_noise); synthetic: 'none' = a clean
    # depth image, any other = the depth sensor noise model
    rate: float | None = None  # stream rate in Hz; None = 60 (skeleton) or camera_node.yaml's (camera)
    output_dir: str = "bags"
    domain_id: int | None = None
    namespace: str = ""  # ROS namespace of every node and of the monitor ("" = the root namespace)
    log_dir: str | None = None
    status: str = "auto"  # auto | line | lines | off
    startup_timeout: float = 60.0
    grace_s: float = 1.0  # after the player ends, before stopping
    # source policy (launcher.policy_episodes): episodes, the checkpoint (None = the shipped one), the std of the
    # start states' perturbation (GraspEnv.perturb), and an episode length override (None = the checkpoint env's)
    episodes: int = 1
    checkpoint: str | None = None
    sigma: float = 0.0
    episode_s: float | None = None
    cpus: int = 0  # pin the whole graph (this process and every node) to the first N CPUs it may use, as
    # ``taskset -c 0..N-1`` does: what a loaded or slower computer looks like; 0 = no pinning
    foxglove: str | None = None  # [HOST:]PORT: foxglove_node serves the live graph to the Foxglove app there
    loop: bool = False  # the stream starts again at its end (camera_node / skeleton_player ``loop``): a new
    # episode per pass, the synthetic camera with the next seed; the run ends at --duration or Ctrl-C

    def resolved_source(self) -> str:
        """``source``, or its default: 'skeleton' with a bag, else 'synthetic'."""
        return self.source or ("skeleton" if self.bag else "synthetic")
