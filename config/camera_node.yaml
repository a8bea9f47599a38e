# camera_node: depth camera driver (docs/hpe.md). Publishes /camera/depth/image_raw (16UC1 mm, 0 = invalid)
# and /camera/depth/camera_info with sensor-data QoS; synthetic also /hand_pose/skeleton_gt and /object/initial_pose.
camera_node:
  ros__parameters:
    source: synthetic            # synthetic | file | realsense
    rate_hz: 30.0                # frame rate (realsense: stream fps: 6, 15, 30, 60 or 90)
    intrinsics_yaml: ""          # "" = <png folder>/intrinsics.yaml if present, else config/camera_intrinsics.yaml
    width: 0                     # 0 = the intrinsics' size (realsense: 848x480)
    height: 0
    frame_id: camera_depth_optical_frame
    loop: false                  # finite sources: start again at the end instead of exiting
    start_delay_s: 1.0           # after /object/initial_pose, before the first frame
    wait_for_subscribers: 0      # after the delay, also wait for this many subscribers of the depth image
    # synthetic
    hand_yaml: hands/mpl_right.yaml
    scene_yaml: scene.yaml       # object, table and the camera pose (camera: position, look_at)
    seed: 0
    loop_seed_step: 1            # next pass uses seed + pass * loop_seed_step (0 = the same demonstration)
    noise_scale: 1.0             # DepthNoise().scaled(noise_scale); 0 = clean depth
    max_range_m: 1.5
    publish_ground_truth: true
    # file
    input_path: ""               # folder of 16-bit PNGs (mm), or a rosbag2 directory / .mcap / .db3
    bag_topic: /camera/depth/image_raw
    bag_camera_info_topic: /camera/depth/camera_info
    # realsense
    serial: ""
