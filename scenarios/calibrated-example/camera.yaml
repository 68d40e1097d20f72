# A ROS camera_info file (camera_calibration's format) of a 640 x 480 camera with
# plumb-bob lens distortion.
image_width: 640
image_height: 480
camera_name: example
camera_matrix:
  rows: 3
  cols: 3
  data: [812.4, 0, 331.7, 0, 809.1, 244.2, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.28, 0.09, 0.001, -0.0005, -0.01]
