image: lab.pgm
resolution: 0.05
origin: [-1.0, -0.6, 0.0]  # x, y, yaw
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
saved_by: make_maps.py
