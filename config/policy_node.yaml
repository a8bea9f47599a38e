# policy_node parameters (docs/imitation.md "The policy node"). Load with: --ros-args --params-file config/policy_node.yaml
# In: /sim/state (Float64MultiArray, full physics state + ctrl), /sim/episode (Int32, latched).
# Out: /hand_model/actions (JointState, the hand's actuator names, stamped), /diagnostics.
# Services: ~/start, ~/stop (std_srvs/Trigger).
policy_node:
  ros__parameters:
    checkpoint: ""                # "" = the shipped models/grasp_policy.pt (read-only)
    hand_yaml: ""                 # "" = the checkpoint's environment's hand (read-only)
    scene_yaml: ""                # "" = the checkpoint's environment's scene (read-only)
    rate_hz: 0.0                  # actions per simulated second (sim clock); 0 = the checkpoint's control rate (30 Hz) (read-only)
    deterministic: true           # the policy's mean action; false: Gaussian sample around it
    sample_std: 0.22              # std of that sample, normalised action units ([-1, 1])
    seed: 0                       # seed of the sampled actions (read-only)
    stale_after_s: 0.5            # /sim/state older than this: stop publishing (sim_node's watchdog relaxes the hand)
    autostart: true               # act from the start; false: wait for ~/start (read-only)
    diagnostics_rate_hz: 1.0      # (read-only)
