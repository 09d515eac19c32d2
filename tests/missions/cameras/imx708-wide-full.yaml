%YAML 1.2
---
image_width: 4608
image_height: 2592
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1865.7424124812962, 0., 2304., 0., 1958.0424109249116, 1296.,
       0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0., 0., 0., 0., 0. ]
