# sim_node parameters (docs/live_graph.md). Load with: --ros-args --params-file config/sim_node.yaml
sim_node:
  ros__parameters:
    hand_yaml: hands/mpl_right.yaml   # hand mapping (path, or relative to config/)
    scene_yaml: scene.yaml            # object, table, timestep
    physics_dt: 0.0                   # s; 0 = the scene's timestep
    publish_rate_hz: 60.0             # physics catch-up + publishing (wall clock)
    watchdog_timeout_s: 0.5           # no actions for this long: fingers to neutral, base held
    snap_first_command: true          # after a reset, place the hand at the first command
    frame_id: world
    render_rate_hz: 0.0               # /camera/sim/image_raw (rgb8); 0 = off; needs MUJOCO_GL=egl
    render_width: 320
    render_height: 240
    render_camera: overview
    diagnostics_rate_hz: 1.0
    marker_rate_hz: 15.0              # /sim/markers: collision geoms of hand, object, table in world; 0 = off
    tf_rate_hz: 30.0                  # /sim/transforms (+ /tf with tf2_msgs): hand_base_link, object; 0 = off
    publish_clock: true               # /clock (rosgraph_msgs/Clock): the simulated time, for use_sim_time nodes
    storm_resets: 5                   # this many unstable resets within storm_window_s (a reset storm):
    storm_window_s: 2.0               # hold the scene's default start unstepped, /diagnostics ERROR, until /sim/reset
