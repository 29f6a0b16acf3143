%YAML:1.0
---
model_type: MEI
camera_name: camera
image_width: 752
image_height: 480
mirror_parameters:
   xi: 8.1261505894146113e-01
distortion_parameters:
   k1: -3.4247886078397966e-01
   k2: 1.7108792755973357e-01
   p1: -6.6653144364906686e-04
   p2: 7.2311255846767091e-04
projection_parameters:
   gamma1: 8.3406249735437791e+02
   gamma2: 8.3140606765916948e+02
   u0: 3.7432007355249738e+02
   v0: 2.5422391621480082e+02
