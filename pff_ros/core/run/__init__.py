"""Strategies and running them: the strategy and its JSON form (:mod:`.strategy`),
execution step after step (:mod:`.execution`), verification from random starts
(:mod:`.verification`), Monte Carlo robustness (:mod:`.robustness`), the field
compiler's run control (:mod:`.run_control`), recorded sample runs for pictures
(:mod:`.samples`), batch and feeder runs (:mod:`.batches`) and parked layouts
(:mod:`.parking`)."""
