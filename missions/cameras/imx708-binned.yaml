%YAML 1.2
---
image_width: 2304
image_height: 1296
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1773.9244383143994, 0., 1152., 0., 1733.1547280645818, 648.,
       0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0., 0., 0., 0., 0. ]
