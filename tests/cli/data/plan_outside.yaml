%YAML:1.0
---
image: "tests/data/tracking/surgt_labelling_invivo/left_0000.png"
image_width: 720
image_height: 576
points: !!opencv-matrix
   rows: 2
   cols: 2
   dt: d
   data: [ 20., 540., 60., 540. ]
task: hold
spacing_mm: 1.
speed_mm_s: 2.
