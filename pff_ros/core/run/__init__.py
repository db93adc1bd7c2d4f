"""Strategies and running them: the strategy and its JSON form (:mod:`.strategy`),
execution step after step (:mod:`.execution`), verification from random starts
(:mod:`.verification`), Monte Carlo robustness (:mod:`.robustness`), the field
compiler's run control (:mod:`.run_control`) and recorded sample runs for pictures
(:mod:`.samples`)."""
