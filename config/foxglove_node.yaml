# foxglove_node parameters (docs/live_graph.md). Load with: --ros-args --params-file config/foxglove_node.yaml
# `hand-retarget teleop --foxglove [HOST:]PORT` and the launch file's foxglove:=[HOST:]PORT set address.
foxglove_node:
  ros__parameters:
    address: "127.0.0.1:8765"     # [HOST:]PORT of the WebSocket server; HOST 0.0.0.0 = every interface, PORT 0 = any free
    image_rate_hz: 10.0           # most depth + skeleton images a second on /camera/depth/skeleton (0 = none)
    jpeg_quality: 80
    rates_period_s: 1.0           # /rates every this many seconds
    rate_window_s: 2.0            # the rates on /rates are over this window
