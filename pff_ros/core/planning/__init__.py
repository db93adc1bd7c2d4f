"""Planning strategies: the front door :func:`~pff_ros.core.planning.planner.plan`, its
family registry (:mod:`.registry`), what families share (:mod:`.plan_context`), the
families (:mod:`.families`, pushes in :mod:`.push_plans`, partial poses in
:mod:`.partial`, grammars in :mod:`.grammar`), step durations (:mod:`.durations`),
batches and feeders (:mod:`.batch`), parked layouts (:mod:`.parking`) and sorters
(:mod:`.sorting`)."""
