# The M-CHIP array with pixel-wise control (the next generation the paper argues for).
# actuators (180 x 240 um each; 141 x 105 pixels, over 59,000 actuators), about 10 uN per
# actuator, controllable row by row only.
name: m_chip_pixel
description: Cornell M-CHIP with pixel-wise control (the next generation argued for in §6.2)
kind: array
geometry:
  origin: [-0.0126, -0.01269]
  pitch: [0.00024, 0.00018]   # x: 240 um, y: 180 um
  rows: 141
  cols: 105
control: pixel
directions: [[1, 0], [0, 1], [-1, 0], [0, -1]]
direction_names: ["+x", "+y", "-x", "-y"]
magnitude: {mode: binary}
duty_cycle: {frames: 8}      # magnitude by duty cycle: each actuator on for k of 8 frames (msg_docs/devices.md)
force_per_area: 231.0         # 10 uN per actuator over a 180 x 240 um pixel, N/m^2
update_rate_hz: 100
dynamics: {translational_mobility: 0.0000433, rotational_mobility: 0.0000433}  # ~10 mm/s at full force
# no rim: a part whose centroid leaves the active area is lost
boundary: open
