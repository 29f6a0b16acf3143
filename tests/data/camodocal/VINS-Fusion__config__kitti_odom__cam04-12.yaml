%YAML:1.0
---
model_type: PINHOLE
camera_name: camera
image_width: 1241
image_height: 376
distortion_parameters:
   k1: 0
   k2: 0
   p1: 0
   p2: 0
projection_parameters:
   fx: 7.070912000000e+02
   fy: 7.070912000000e+02
   cx: 6.018873000000e+02
   cy: 1.831104000000e+02
