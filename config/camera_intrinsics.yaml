# Intrinsics of the synthetic depth camera (ROS camera_calibration / camera_info_manager layout).
# OpenCV/ROS pixel convention; no distortion (a rectified depth image). camera_node's `width`/`height`
# parameters rescale this lens to another resolution; the realsense source uses the device's own.
# 285 px at 320x240: 58.6° x 45.7° field of view (narrower than a D435's 87° x 58°: the hand fills more
# of the image at 0.5-0.7 m).
image_width: 320
image_height: 240
camera_name: depth
camera_matrix:
  rows: 3
  cols: 3
  data: [285.0, 0.0, 160.0, 0.0, 285.0, 120.0, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.0, 0.0, 0.0, 0.0, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [285.0, 0.0, 160.0, 0.0, 0.0, 285.0, 120.0, 0.0, 0.0, 0.0, 1.0, 0.0]
