#!/usr/bin/env bash
# Demo: the live graph on a synthetic operator -- skeleton_player (a freshly synthesised demonstration with
# the hpe noise model) -> retarget_node (IK + Hybrid PSO) -> sim_node (MuJoCo), recorded by recorder_node
# into bags/ (one rosbag2 / MCAP bag per episode) -- with a live status line; at the end it prints where
# the bag is, the recorded episode's metrics and those of replaying the bag offline through the optimiser.
# Stops at the end of the demonstration (~6 s of streaming) or after DEMO_DURATION s, whichever is first.
# Run through `make demo`, which sets up .venv, AMENT_PREFIX_PATH and loopback discovery first.
# Extra arguments go to `hand-retarget teleop` (e.g. --seed 3, --object cylinder, --method ik, --eval physics).
set -euo pipefail
cd "$(dirname "$0")/.."
export MUJOCO_GL=${MUJOCO_GL:-egl}
export AMENT_PREFIX_PATH=${AMENT_PREFIX_PATH:-$PWD/.venv}
mkdir -p bags
exec .venv/bin/hand-retarget teleop --duration "${DEMO_DURATION:-12}" --record --replay --output-dir bags "$@"
