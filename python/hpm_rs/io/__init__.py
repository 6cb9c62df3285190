"""Everything a run reads and writes: checkpoints (:mod:`.checkpoint`), the time series
(:mod:`.timeseries`), particle frames and :func:`load` (:mod:`.frames`), particle files
(:mod:`.particles`), the checks behind scene files (:mod:`.scenefile`) and the user's cache
of results kept between runs (:mod:`.cache`)."""
