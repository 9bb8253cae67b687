"""The concrete specimen studies of §4: shared cases (:mod:`.cases`), seed ensembles (:mod:`.ensemble`),
bond softening, contact moments and lateral control (:mod:`.softening`), damping (:mod:`.damping`) and
their figures (:mod:`.plots`)."""
