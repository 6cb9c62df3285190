"""Everything a run reads and writes: checkpoints (:mod:`.checkpoint`), the time series
(:mod:`.timeseries`), particle frames and :func:`load` (:mod:`.frames`), particle files
(:mod:`.particles`) and the checks behind scene files (:mod:`.scenefile`)."""
