# hpe_node parameters (docs/hpe.md). Load with: --ros-args --params-file config/hpe_node.yaml
# In: /camera/depth/image_raw (16UC1 mm | 32FC1 m) + /camera/depth/camera_info (sensor-data QoS).
# Out: /hand_pose/skeleton (PoseArray, 21 joints MANO order, camera optical frame; empty = no hand),
#      /hand_pose/markers (MarkerArray), /diagnostics (per-frame times).
hpe_node:
  ros__parameters:
    checkpoint: ""                # "" = the shipped src/hand_pose_estimator/models/hpe_small.pt
    device: cpu                   # cpu | cuda
    threads: 1                    # torch intra-op threads
    refine: true                  # second pass around the first estimate (-0.4 mm error, +2.6 ms; bench_hpe)
    diagnostics_rate_hz: 1.0
    marker_radius: 0.007          # m
    publish_markers: true
