# The M-CHIP array with pixel-wise control, with two rails (fences) bolted along its left
# and bottom edges, as feeders bolt on rails: parts pushed left or down stop against them,
# so push plans (issue 24) give one pose.  Otherwise the same as m_chip_pixel.
# 141 x 105 pixels of 180 x 240 um, four binary actuators each, about 10 uN per actuator.
name: m_chip_pixel_rails
description: Cornell M-CHIP with pixel-wise control and two rails bolted along its left and bottom edges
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
# no rim: a part whose centroid leaves the active area over the open sides is lost
boundary: open
# x0 = -0.0126 and y0 = -0.01269 (origin); the array is 105 x 240 um by 141 x 180 um
fences:
  - [[-0.0126, -0.01269], [-0.0126, 0.01269]]    # left edge
  - [[-0.0126, -0.01269], [0.0126, -0.01269]]    # bottom edge
