# Stanford organic ciliary array (§1): 16 x 16 motion pixels over about 2 cm x 2 cm,
# four actuators per pixel (+x, +y, -x, -y), each pixel driven on its own.
name: microcilia
description: Stanford organic microcilia array, 16 x 16 pixels x 4 actuators, pixel-wise, binary
kind: array
geometry:
  origin: [-0.01, -0.01]      # lower-left corner of pixel (0, 0), m
  pitch: [0.00125, 0.00125]   # pixel size, m
  rows: 16
  cols: 16
control: pixel
directions: [[1, 0], [0, 1], [-1, 0], [0, -1]]
direction_names: ["+x", "+y", "-x", "-y"]
magnitude: {mode: binary}
duty_cycle: {frames: 8}      # magnitude by duty cycle: each actuator on for k of 8 frames (msg_docs/devices.md)
force_per_area: 1.0           # N/m^2 of one fully-on actuator direction (nominal)
update_rate_hz: 50
dynamics: {translational_mobility: 0.01, rotational_mobility: 0.01}
# the rim stops parts (contact simulation); a part cannot leave the active area
boundary: wall
