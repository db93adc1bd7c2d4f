"""What a field does to a part, without simulating it: equilibria, turn and squeeze
functions (:mod:`.equilibria`), potentials and guarantees (:mod:`.analysis`),
Goldberg's planner on squeeze functions (:mod:`.goldberg`) and squeeze-only orienting
in the field and gripper models (:mod:`.orienting`)."""
