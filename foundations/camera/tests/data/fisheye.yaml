# A fisheye camera_info (equidistant model, k1 k2 k3 k4), flow style as some drivers write it.
image_width: 848
image_height: 800
camera_name: fisheye_left
camera_matrix: {rows: 3, cols: 3, data: [286.2, 0, 421.3, 0, 286.4, 398.9, 0, 0, 1]}
distortion_model: equidistant
distortion_coefficients: {rows: 1, cols: 4, data: [-0.0075, 0.043, -0.041, 0.0078]}
