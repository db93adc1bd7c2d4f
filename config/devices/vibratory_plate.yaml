# Vibratory plate clamped along one edge (§2.2, Fig. 6, Fig. 22): each of its modes puts a
# nodal line on the plate; parts are attracted to the node and settle on it, free along it.
# The vocabulary lists the fields it can realise.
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
  # Straight nodes through the plate's middle.  The paper's nodes (Fig. 6, Fig. 22) are
  # slightly curved; curved nodes (any polyline) are lifted exactly too, but a part's
  # orientation on a bent node depends on where along it it rests, so the planner notes
  # any node that bends by more than its position tolerance.
  - name: node_a
    description: node across the plate (mode 1)
    field: {type: nodal, magnitude: 1.0, curve: [[-0.25, 0.0], [0.25, 0.0]]}
  - name: node_b
    description: node tilted by 60 degrees (mode 2)
    field: {type: nodal, magnitude: 1.0, curve: [[-0.11547, -0.2], [0.11547, 0.2]]}
  - name: node_c
    description: node tilted by -45 degrees (mode 3)
    field: {type: nodal, magnitude: 1.0, curve: [[-0.2, 0.2], [0.2, -0.2]]}
# the rim stops parts (contact simulation); a part cannot leave the active area
boundary: wall
# Fig. 6: centimetre parts; a millimetre die is refused in one line instead of planned
part_scale:
  min_size: 0.01
  hint: "plate-scale parts: plate_triangle, plate_trapezoid, plate_bar, plate_l_bracket, plate_hex_nut"
