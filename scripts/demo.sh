#!/usr/bin/env bash
# Demo: synthesise a noisy skeleton bag, replay it through IK + Hybrid PSO, write metrics.
# Placeholder (the lead finishes it); run through `make demo`, which sets up .venv first.
set -euo pipefail
cd "$(dirname "$0")/.."
mkdir -p bags
.venv/bin/hand-retarget synth bags/demo_in.mcap --seed 0 --noise hpe
.venv/bin/hand-retarget replay bags/demo_in.mcap bags/demo_out.mcap --method hybrid --eval kinematic
