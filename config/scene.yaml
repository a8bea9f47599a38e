# Task scene shared by the replay CLI, the synthetic operator and the sim node.
scene:
  object:
    shape: sphere          # sphere | cylinder | box
    size: [0.035]          # MuJoCo geom size: sphere [r], cylinder [r, half-height], box [half-extents]
    mass: 0.1              # kg
    friction: [1.0, 0.02, 0.001]
    # pos: [0, 0, 0.035]   # default: resting on the table at the origin
  table_height: 0.0
  timestep: 0.002
  # the contact model of grasping, for every hand (a hand YAML's option: overrides it): pyramidal cones with
  # impratio 1, what the Shadow's and Adroit's files ask for, let a held ball slip out during the lift
  cone: elliptic         # pyramidal | elliptic
  impratio: 5.0
  integrator: implicitfast
# Pose of the depth camera's optical frame in the world (REP 103): the camera->world transform.
camera:
  frame_id: camera_depth_optical_frame
  position: [0.0, 0.45, 0.45]
  look_at: [0.0, -0.05, 0.08]
