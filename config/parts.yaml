# pff_ros part library.  Units: metres, body frame.  Each part is either
#   polygons: a list of pads; a pad is a ring [[x, y], ...] or [exterior, hole, ...]
#   generator: a named generator with its parameters (deterministic, seeded)
# `pff parts` lists them; any command that takes PART accepts these names.
default: chip_4x2mm
parts:
  square:
    description: 2 mm square (symmetry 4)
    polygons: [[[-0.001, -0.001], [0.001, -0.001], [0.001, 0.001], [-0.001, 0.001]]]
  rect_3x1:
    description: 3 mm x 1 mm rectangle (symmetry 2)
    polygons: [[[-0.0015, -0.0005], [0.0015, -0.0005], [0.0015, 0.0005], [-0.0015, 0.0005]]]
  rect_2x1:
    description: 2 mm x 1 mm rectangle (symmetry 2)
    polygons: [[[-0.001, -0.0005], [0.001, -0.0005], [0.001, 0.0005], [-0.001, 0.0005]]]
  triangle:
    description: scalene triangle of Fig. 6 type, 3 mm base
    polygons: [[[0.0, 0.0], [0.003, 0.0], [0.001, 0.002]]]
  trapezoid:
    description: trapezoid of Fig. 6 type, 3 mm base, 1.5 mm high
    polygons: [[[0.0, 0.0], [0.003, 0.0], [0.002, 0.0015], [0.0005, 0.0015]]]
  l_shape:
    description: L-shaped chip, 3 mm x 2 mm, 1 mm arms (asymmetric)
    polygons: [[[0.0, 0.0], [0.003, 0.0], [0.003, 0.001], [0.001, 0.001], [0.001, 0.002], [0.0, 0.002]]]
  dumbbell:
    description: Fig. 9 - 2 mm and 1 mm squares on a 50 um rod, 8 mm apart (centroid outside the big square)
    polygons: [[[-0.001, -0.001], [0.001, -0.001], [0.001, -0.000025], [0.0075, -0.000025],
                [0.0075, -0.0005], [0.0085, -0.0005], [0.0085, 0.0005], [0.0075, 0.0005],
                [0.0075, 0.000025], [0.001, 0.000025], [0.001, 0.001], [-0.001, 0.001]]]
  s_part_10:
    description: Fig. 18 S-part, four square feet of area 10 (paper units of 0.1 mm; r_A = 12, r_B = 4, phi = 60 deg)
    generator: s_part
    r_a: 0.0012
    r_b: 0.0004
    phi_deg: 60.0
    foot_area: 0.0000001
  s_part_5:
    description: Fig. 18 S-part with feet of area 5
    generator: s_part
    r_a: 0.0012
    r_b: 0.0004
    phi_deg: 60.0
    foot_area: 0.00000005
  s_part_1:
    description: Fig. 18 S-part with feet of area 1
    generator: s_part
    r_a: 0.0012
    r_b: 0.0004
    phi_deg: 60.0
    foot_area: 0.00000001
  chip_4x2mm:
    description: 4 mm x 2 mm MEMS die (the default part)
    polygons: [[[-0.002, -0.001], [0.002, -0.001], [0.002, 0.001], [-0.002, 0.001]]]
  chip_1x1mm:
    description: 1 mm x 1 mm chip (the small part of the sorting example)
    polygons: [[[-0.0005, -0.0005], [0.0005, -0.0005], [0.0005, 0.0005], [-0.0005, 0.0005]]]
  die_3x3mm:
    description: 3 mm x 3 mm x 0.5 mm die (footprint)
    polygons: [[[-0.0015, -0.0015], [0.0015, -0.0015], [0.0015, 0.0015], [-0.0015, 0.0015]]]
  washer:
    description: 3 mm square washer with a 1 mm off-centre square hole (a pad with a hole)
    polygons: [[[[-0.0015, -0.0015], [0.0015, -0.0015], [0.0015, 0.0015], [-0.0015, 0.0015]],
                [[0.0001, 0.0001], [0.0011, 0.0001], [0.0011, 0.0011], [0.0001, 0.0011]]]]
  plate_triangle:
    description: vibratory plate (Fig. 6) - scalene triangle, 6 cm base, 4 cm high
    polygons: [[[0.0, 0.0], [0.06, 0.0], [0.02, 0.04]]]
  plate_trapezoid:
    description: vibratory plate (Fig. 6) - trapezoid, 6 cm base, 3 cm top, 3 cm high
    polygons: [[[0.0, 0.0], [0.06, 0.0], [0.04, 0.03], [0.01, 0.03]]]
  plate_bar:
    description: vibratory plate - 8 cm x 2 cm bar (symmetry 2)
    polygons: [[[-0.04, -0.01], [0.04, -0.01], [0.04, 0.01], [-0.04, 0.01]]]
  plate_l_bracket:
    description: vibratory plate - L bracket, 6 cm x 4 cm, 2 cm arms (asymmetric)
    polygons: [[[0.0, 0.0], [0.06, 0.0], [0.06, 0.02], [0.02, 0.02], [0.02, 0.04], [0.0, 0.04]]]
  plate_hex_nut:
    description: vibratory plate - hexagon nut, 3 cm across flats, 1.6 cm hole (symmetry 6)
    polygons: [[[[0.015, 0.0086602], [0.0, 0.0173205], [-0.015, 0.0086603], [-0.015, -0.0086602], [-0.0, -0.0173205], [0.015, -0.0086602]],
                [[0.008, 0.0], [0.0069282, -0.004], [0.004, -0.0069282], [0.0, -0.008], [-0.004, -0.0069282], [-0.0069282, -0.004], [-0.008, -0.0], [-0.0069282, 0.004], [-0.004, 0.0069282], [-0.0, 0.008], [0.004, 0.0069282], [0.0069282, 0.004]]]]
  star_1000:
    description: 1,000-vertex random star (seeded), radius 0.5-1.5 mm, for scale tests
    generator: random_star
    vertices: 1000
    r_min: 0.0005
    r_max: 0.0015
    seed: 7
