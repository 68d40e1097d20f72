# A camera_info file as ROS's camera_calibration writes it (camera_info_manager format):
# a 640x480 camera with barrel distortion, the calibration of the bundled examples.
image_width: 640
image_height: 480
camera_name: head_camera
camera_matrix:
  rows: 3
  cols: 3
  data: [812.4, 0., 331.7, 0., 809.1, 244.2, 0., 0., 1.]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.28, 0.09, 0.001, -0.0005, -0.01]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1., 0., 0., 0., 1., 0., 0., 0., 1.]
projection_matrix:
  rows: 3
  cols: 4
  data: [745.2, 0., 330.1, 0., 0., 768.9, 243.6, 0., 0., 0., 1., 0.]
