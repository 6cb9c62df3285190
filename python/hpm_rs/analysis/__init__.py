"""What a run is compared with and measured by: water-wave theory and the nonlinear
reference (:mod:`.theory`), the free-surface estimator (:mod:`.surface`) and the thin-plate
theory of the oscillating plate (:mod:`.plate`)."""
