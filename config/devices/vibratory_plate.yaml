# Vibratory plate clamped along one edge (§2.2, Fig. 6, Fig. 22): its modes put slightly
# curved nodal lines on the plate; parts are attracted to a node.  The vocabulary lists the
# fields it can realise.
name: vibratory_plate
description: 50 cm x 40 cm plate clamped on one edge; a vocabulary of nodal-line fields
kind: plate
geometry:
  origin: [-0.25, -0.2]
  size: [0.5, 0.4]
control: global
magnitude: {mode: continuous}
force_per_area: 1.0
update_rate_hz: 10
dynamics: {translational_mobility: 0.05, rotational_mobility: 0.05}
vocabulary:
  - name: node_a
    description: nearly straight node across the plate, slightly bowed
    field: {type: nodal, magnitude: 1.0,
            curve: [[-0.25, -0.01], [-0.125, 0.004], [0.0, 0.008], [0.125, 0.004], [0.25, -0.01]]}
  - name: node_b
    description: node tilted by about 60 degrees, curved the other way
    field: {type: nodal, magnitude: 1.0,
            curve: [[-0.1, -0.2], [-0.045, -0.1], [0.0, 0.0], [0.045, 0.1], [0.1, 0.2]]}
  - name: node_c
    description: node tilted by about -45 degrees
    field: {type: nodal, magnitude: 1.0,
            curve: [[-0.2, 0.2], [-0.1, 0.098], [0.0, 0.0], [0.1, -0.102], [0.2, -0.2]]}
# the rim stops parts (contact simulation); a part cannot leave the active area
boundary: wall
