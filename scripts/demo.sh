#!/usr/bin/env bash
# Demo, the main job: the whole live graph on the embedded default -- a synthetic operator seen by a synthetic
# depth camera. camera_node (MuJoCo depth renders of a human hand, the object and the table, with depth sensor
# noise) -> hpe_node (the shipped CNN) -> retarget_node (IK + Hybrid PSO) -> sim_node (MuJoCo), recorded by
# recorder_node into bags/ (one rosbag2 / MCAP bag per episode), with a live status line. At the end it prints
# the HPE's joint error against the camera's ground truth (/hand_pose/skeleton_gt), the rates and latency,
# where the bag is, the recorded episode's lifting metrics and those of replaying the bag offline through
# the optimiser, then writes beside the bag a video of the episode (the simulated hand and object beside the
# depth image with the HPE skeleton: the bag records the depth stream) and a plot over time (object height
# and lifting, HPE error, latency, rates) and prints their paths.
# Stops at the end of the demonstration or after DEMO_DURATION s, whichever is first.
# Run through `make demo`, which sets up .venv, AMENT_PREFIX_PATH and loopback discovery first.
# Extra arguments go to `hand-retarget teleop` (e.g. --seed 3, --object cylinder, --method ik, --eval physics,
# --source skeleton for the skeleton player without camera and HPE).
set -euo pipefail
cd "$(dirname "$0")/.."
export MUJOCO_GL=${MUJOCO_GL:-egl}
export AMENT_PREFIX_PATH=${AMENT_PREFIX_PATH:-$PWD/.venv}
mkdir -p bags
exec .venv/bin/hand-retarget teleop --duration "${DEMO_DURATION:-30}" --record --record-depth --replay --pictures \
    --output-dir bags "$@"
