# The ideal device: realises any field (continuous directions and magnitudes) over 2 cm x 2 cm.
name: ideal
description: any field, continuous directions and magnitudes, 2 cm x 2 cm workspace
kind: ideal
geometry:
  origin: [-0.01, -0.01]
  size: [0.02, 0.02]
control: field
magnitude: {mode: continuous}
force_per_area: 1.0
update_rate_hz: 100
dynamics: {translational_mobility: 0.01, rotational_mobility: 0.01}
# no rim: a part whose centroid leaves the active area is lost
boundary: open
