"""skeleton_player: publishes a bag's /hand_pose/skeleton stream at its recorded timing (wall clock).

The published names are relative (``hand_pose/skeleton``, ``object/initial_pose``: they follow the node's
namespace); the bag's topics are read by their absolute names (``/hand_pose/skeleton``, as the recorder
stores them, docs/contracts.md §2). The bag's first /object/pose goes out first on object/initial_pose
(transient local), so the sim
places the object where the demonstration had it. Malformed frames are skipped with a warning;
empty ones ("no hand") are published as they are. The node exits when the bag is done, unless
``loop`` (each pass republishes the initial pose, which resets the sim).
"""

from __future__ import annotations

import sys
import time
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseArray, PoseStamped
from rclpy.node import Node
from rclpy.parameter import Parameter

from hand_retarget_ros import topics
from hand_retarget_ros.bags.read import read_skeleton_bag
from hand_retarget_ros.bags.typestore import BagError
from hand_retarget_ros.ros import convert as rc
from hand_retarget_ros.ros.nodes import LATCHED_QOS, ConfigError, LogLimiter, declare, make_executor, run_node


class SkeletonPlayer(Node):
    def __init__(self, overrides: dict | None = None, **node_kwargs: Any) -> None:
        """``overrides``: parameter name -> value (over the params file); ``node_kwargs`` go to ``Node``."""
        super().__init__(
            "skeleton_player",
            parameter_overrides=[Parameter(k, value=v) for k, v in (overrides or {}).items()],
            **node_kwargs,
        )
        self.bag_path = declare(self, "bag", "", "rosbag2 directory or .mcap/.db3 file to play", True)
        self.topic = declare(
            self, "topic", topics.SKELETON, "skeleton topic published (relative: in the node's namespace)", True
        )
        self.bag_topic = declare(
            self, "bag_topic", "", "skeleton topic in the bag; empty: '/' + topic without the leading '/'", True
        )
        self.bag_topic = self.bag_topic or "/" + self.topic.lstrip("/")
        self.object_topic = declare(
            self, "object_topic", topics.bag(topics.OBJECT_POSE), "object pose topic in the bag", True
        )
        self.rate_scale = declare(
            self, "rate_scale", 1.0, "playback speed factor (2 = twice as fast)", True, float_range=(0.01, 100.0)
        )
        self.loop = declare(self, "loop", False, "start over at the end instead of exiting", True)
        self.restamp = declare(
            self, "restamp", True, "header.stamp = now at publish (latency tracing); false keeps the bag's stamps", True
        )
        self.start_delay = declare(
            self,
            "start_delay_s",
            1.0,
            "wait before the first frame (subscribers connect)",
            True,
            float_range=(0.0, 3600.0),
        )
        self.min_subscribers = declare(
            self,
            "wait_for_subscribers",
            0,
            "after start_delay_s, also wait until the skeleton topic has this many subscribers",
            True,
            int_range=(0, 100),
        )
        self.wait_for_sim = declare(
            self,
            "wait_for_sim_s",
            5.0,
            "after start_delay_s, wait up to this long until object/initial_pose has a subscriber (the sim), so "
            "that no frame goes out before the sim's reset (0: do not wait)",
            True,
            float_range=(0.0, 3600.0),
        )
        if not self.bag_path:
            raise ConfigError("parameter 'bag' is required")
        if not (np.isfinite(self.rate_scale) and self.rate_scale > 0):
            raise ConfigError(f"rate_scale must be > 0, got {self.rate_scale}")
        if not self.start_delay >= 0:
            raise ConfigError(f"start_delay_s must be >= 0, got {self.start_delay}")
        self.bag = read_skeleton_bag(self.bag_path, self.bag_topic, self.object_topic)
        if not self.bag.frames:
            raise BagError(f"{self.bag_path}: topic {self.bag_topic} has no messages")
        stamps = np.array([f.stamp_ns for f in self.bag.frames], dtype=np.int64)
        self.offsets = np.maximum.accumulate(stamps - stamps[0]) * 1e-9 / self.rate_scale
        self.pub = self.create_publisher(PoseArray, self.topic, 10)
        self.pub_init = self.create_publisher(PoseStamped, topics.OBJECT_INITIAL_POSE, LATCHED_QOS)
        self.warn = LogLimiter(self.get_logger())
        self.get_logger().info(
            f"{self.bag_path}: {len(self.bag.frames)} frames at {self.bag.rate_hz:.1f} Hz "
            f"({self.offsets[-1]:.2f} s at x{self.rate_scale:g})"
        )

    def _publish_initial_pose(self) -> None:
        if self.bag.object_pose is not None:
            pos, quat = self.bag.object_pose
            self.pub_init.publish(rc.pose_stamped(pos, quat, self.get_clock().now().nanoseconds, "world"))

    def play(self) -> int:
        """Play (and loop); returns the exit code. Callbacks of the node run while it waits."""
        ex = make_executor(self.context)
        ex.add_node(self)

        # paced on the wall clock also on use_sim_time (the recording's timing is real time); restamped
        # frames carry get_clock()'s time, i.e. simulated time there
        def wait_until(t: float) -> None:
            while (rem := t - time.monotonic()) > 0:
                ex.spin_once(timeout_sec=rem)

        self._publish_initial_pose()
        wait_until(time.monotonic() + self.start_delay)
        if self.bag.object_pose is not None and self.wait_for_sim > 0:
            # the latched pose reaches the sim only once discovery has matched the two (seen taking 1 s on a
            # loaded machine): a frame before that would reach retarget_node before the sim's new episode
            t_end = time.monotonic() + self.wait_for_sim
            while self.pub_init.get_subscription_count() < 1 and time.monotonic() < t_end:
                ex.spin_once(timeout_sec=0.02)
            if self.pub_init.get_subscription_count() < 1:
                self.get_logger().info(f"no subscriber on object/initial_pose after {self.wait_for_sim:g} s: playing")
            else:
                wait_until(time.monotonic() + 0.1)  # the transient-local sample's delivery and the sim's reset
        t_wait = time.monotonic()
        while self.pub.get_subscription_count() < self.min_subscribers:
            if time.monotonic() - t_wait > 5.0:
                self.get_logger().info(
                    f"waiting for {self.min_subscribers} subscribers on {self.topic} "
                    f"({self.pub.get_subscription_count()} now)"
                )
                t_wait = time.monotonic()
            ex.spin_once(timeout_sec=0.02)
        passes = 0
        while True:
            if passes:
                self._publish_initial_pose()
            sent = skipped = 0
            t0 = time.monotonic()
            for k, fr in enumerate(self.bag.frames):
                wait_until(t0 + self.offsets[k])
                if fr.error is not None:
                    skipped += 1
                    self.warn(fr.error, f"skipping frame {k} (stamp {fr.stamp_ns}): {fr.error}", "warning")
                    continue
                stamp = self.get_clock().now().nanoseconds if self.restamp else fr.stamp_ns
                pts = np.empty((0, 3)) if fr.joints is None else fr.joints
                self.pub.publish(rc.points_to_pose_array(pts, stamp, fr.frame_id))
                sent += 1
            passes += 1
            self.get_logger().info(
                f"pass {passes}: published {sent} frames, skipped {skipped} malformed, in {time.monotonic() - t0:.2f} s"
            )
            if not self.loop:
                break
        wait_until(time.monotonic() + 0.2)  # let reliable writers deliver the last frames
        ex.remove_node(self)
        return 0


def main(args: list[str] | None = None, overrides: dict | None = None) -> int:
    """Entry point; ``overrides`` (parameter name -> value) is how ``hand-retarget play`` configures it."""
    return run_node(
        lambda: SkeletonPlayer(overrides), "skeleton_player", args, spin=lambda node: node.play(), fatal={BagError: 2}
    )


if __name__ == "__main__":
    sys.exit(main())
