# skeleton_player parameters (docs/live_graph.md). Load with: --ros-args --params-file config/skeleton_player.yaml
skeleton_player:
  ros__parameters:
    bag: ""                           # required: rosbag2 directory or .mcap / .db3 file
    topic: hand_pose/skeleton         # published (relative: in the node's namespace)
    bag_topic: ""                     # in the bag; empty: /hand_pose/skeleton (the topic with a leading /)
    object_topic: /object/pose        # its first message goes out on /object/initial_pose
    rate_scale: 1.0
    loop: false
    restamp: true                     # header.stamp = now at publish
    start_delay_s: 1.0
    wait_for_sim_s: 5.0               # then wait up to this long for a subscriber of object/initial_pose (the sim)
    wait_for_subscribers: 0           # then also wait until the topic has this many subscribers
