# retarget_node parameters (docs/live_graph.md). Load with: --ros-args --params-file config/retarget_node.yaml
retarget_node:
  ros__parameters:
    hand_yaml: hands/mpl_right.yaml
    scene_yaml: scene.yaml            # also the camera->world transform (camera_* below override it)
    method: hybrid                    # ik | pso | hybrid
    eval_mode: kinematic              # kinematic (FK only, real time) | physics (rollouts, ~9 Hz at 25x50)
    swarm: 15                         # the paper's 25 x 50 measured no better with the physics check on
    iterations: 20
    w_task: 0.8
    w_pose: 0.2
    horizon: 0.1                      # s per particle, physics mode
    threads: 0                        # rollout threads (physics mode, the check); 0 = one per CPU, at most 4
    gating: true                      # full swarm only when > 2 fingertips are near the object
    grip_offset: -1.0                 # m; < 0 = RetargetConfig's default (0.012 kinematic, the authors' 0.004 physics)
    w_smooth: 0.0
    seed: 0
    carry_held: true                  # a held object moves with the palm in the kinematic evaluation
    verify_horizon: 0.15              # s; physics check of IK / previous / PSO optimum; 0 = the paper's Hybrid
    verify_timestep: 0.008            # s, the check's simulation step; 0 = the scene's (8 ms: half the cost of 4 ms)
    verify_disturb: 4.0               # the check's object-escape weight; 0 = rank by E alone
    verify_margin: 0.08               # m; the check runs only while the hand or a candidate is this near the object
    ik_pinch_weight: 0.0              # IK: thumb-tip -> fingertip vectors (DexPilot-style); 0 = off
    ik_pinch_distance: 0.1            # m; input thumb-finger distance beyond which such a vector has no weight
    ik_active_set: true               # IK: true = joints at a limit are held, the step re-solved (false: clamp it)
    ik_angle_weights_near: 0.1        # m; the hand YAML's ik_angle_weights off within this of the object ...
    ik_angle_weights_far: 0.2         # m; ... and in full beyond this
    ik_tip_contact_distance: 0.04     # m; fingertip targets no farther from the object than the human's tips, near it; 0 = off
    ik_scale_window: 30               # frames; eq. 7's scale factor is their median (1 = each frame's own)
    ik_object_scale: true             # a hand larger than the operator's is rescaled about the object near it
    ik_object_scale_near: 0.05        # m; about the object's centre within this of it ...
    ik_object_scale_far: 0.15         # m; ... about the wrist beyond this
    hold: false                       # grasp latch (measured no better; docs/retargeting.md)
    release_distance: 0.06            # m, grasp latch: every IK fingertip this far ...
    release_frames: 10                # ... for this many frames lets the grip go
    empty_behavior: task_only         # on an empty skeleton: task_only | hold
    skeleton_timeout_s: 0.5           # no skeleton for this long: stop publishing (the sim's watchdog takes over)
    state_timeout_s: 0.5              # /sim/state older than this is stale: warned once, diagnostics say so
    diagnostics_rate_hz: 1.0
    sync: false                       # true: the full work on every skeleton, no budget (as replay)
    budget_ms: 0.0                    # per-skeleton wall-clock budget for IK + refinement; 0 = automatic: budget_fraction x the interval of thread CPU time, wall time capped at 0.95 x
    budget_fraction: 0.0              # automatic budget: this share of the measured skeleton interval; 0 = by CPUs (0.6 on one, 0.85 on more)
    check_latency_ms: 28.0            # the physics check may run until this long after the skeleton arrived, past the automatic budget (at most 2 intervals; 0 = within it)
    lookahead: true                   # roll /sim/state forward to when the answer lands, through the actions sent
    publish_target_markers: true      # /retarget/target_markers: the skeleton as retargeted, in world
    # camera_frame_id / camera_position / camera_quat_wxyz: default from scene_yaml
