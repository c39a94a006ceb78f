"""``og-demo``: plan, execute and report a scenario (:mod:`.cli`) on a graph (:mod:`.graph`)."""
