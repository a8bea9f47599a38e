# recorder_node (docs/live_graph.md): rosbag2 (MCAP) episode bags of the live graph.
# Load with: --ros-args --params-file config/recorder_node.yaml
recorder_node:
  ros__parameters:
    topics:
      - hand_pose/skeleton        # relative: resolved in the recorder's namespace
      - hand_model/actions
      - hand_model/joint_states
      - hand_model/keypoints
      - object/pose
      - hand_model/contact_distances
      - sim/state                 # full state + ctrl: the episode start state (docs/imitation.md)
    record_depth: false          # adds /camera/depth/image_raw and /camera/depth/camera_info
    record_scene: true           # adds /sim/markers, /retarget/target_markers, /hand_pose/markers
    record_tf: true              # /tf + /tf_static into every bag, from /sim/transforms(_static)
    output_dir: bags             # one bag directory per episode: <bag_prefix>_<YYYYmmdd-HHMMSS>_ep<NNN>
    bag_prefix: teleop
    autostart: true              # false: wait for /recorder/start
    split_on_episode: true       # new bag when /sim/episode changes (the sim increments it on every reset)
    min_episode_s: 0.5           # s; a shorter episode gets no bag of its own (a reset storm is merged into the open bag)
    max_episodes_per_min: 20     # at most this many episode splits (new bags) a minute, more changes merged; 0 = no limit
    episode_topic: sim/episode
    flush_interval_s: 0.25       # crash safety: at most this much (plus the DDS queue) is lost on SIGKILL
    queue_depth: 1000           # deep: a recorder starved of CPU for a while catches up instead of dropping
    discovery_period_s: 0.25
    episode_info: ""             # JSON object merged into /episode/metadata, e.g. '{"operator": "synthetic"}'
    parameter_nodes: [retarget_node, sim_node]  # relative: in the recorder's namespace
    object_rest_z: -1.0          # m; -1: the first recorded /object/pose height of the episode
    split_grace_s: 1.0           # an episode change: the old bag takes still-queued older messages this long at most
    metadata_topic: /episode/metadata  # in the bag only
    discard_idle_episodes: true  # drop an auto-split / shutdown bag with no message on activity_topics
    activity_topics: [hand_pose/skeleton, hand_model/actions]
    fault_retry_s: 2.0           # after a disk fault (ENOSPC, EROFS, EIO): try a new bag this often
