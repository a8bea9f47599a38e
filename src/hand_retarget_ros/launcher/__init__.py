"""`hand-retarget teleop`'s machinery as a Python API: the live graph as separate node processes, for a
pip-only world (no ``ros2 launch``; ``launch/teleop.launch.py`` starts the same nodes in a ROS install).

* :mod:`.options` -- what a run is asked to do (:class:`TeleopOptions`), the front ends, :class:`TeleopError`;
* :mod:`.graph` -- the graph as one table of nodes (:data:`GRAPH`);
* :mod:`.processes` -- the node processes: environment, command lines, start, stop;
* :mod:`.monitor` -- the launcher's own rclpy node: readiness, the status line, the live metrics;
* :mod:`.session` -- one run (:class:`Teleop`, :func:`run_live`) from :class:`TeleopOptions`;
* :mod:`.analysis` -- the recorded bags afterwards (:func:`analyse_bag`);
* :mod:`.policy_episodes` -- the start states and lengths of ``--source policy`` episodes;
* :mod:`.scene_files` -- the scene file written for ``--object``.

Argument parsing and printing are the CLI's (``hand_retarget_ros.cli.teleop``); benches import from here.
"""

from hand_retarget_ros.launcher.analysis import analyse_bag, live_retarget_config
from hand_retarget_ros.launcher.graph import GRAPH, GT_TOPIC, Graph, NodeSpec, RunInputs
from hand_retarget_ros.launcher.options import SOURCES, TeleopError, TeleopOptions
from hand_retarget_ros.launcher.processes import CLEAN_EXIT, config_dir, node_command, pin, pinned, ros_env
from hand_retarget_ros.launcher.session import Teleop, run_live

__all__ = [
    "CLEAN_EXIT",
    "GRAPH",
    "GT_TOPIC",
    "Graph",
    "NodeSpec",
    "RunInputs",
    "SOURCES",
    "Teleop",
    "TeleopError",
    "TeleopOptions",
    "analyse_bag",
    "config_dir",
    "live_retarget_config",
    "node_command",
    "pin",
    "pinned",
    "ros_env",
    "run_live",
]
