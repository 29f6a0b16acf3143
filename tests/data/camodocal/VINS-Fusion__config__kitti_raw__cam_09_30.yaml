%YAML:1.0
---
model_type: PINHOLE
camera_name: camera
image_width: 1226
image_height: 370
distortion_parameters:
   k1: 0
   k2: 0
   p1: 0
   p2: 0
projection_parameters:
   fx: 7.070912e+02
   fy: 7.070912e+02
   cx: 6.018873e+02
   cy: 1.831104e+02
