"""Running scenes: the run loop (:mod:`.runner`), progress (:mod:`.progress`), the
numerical-stability battery (:mod:`.stress`) and parameter sweeps on Dask (:mod:`.sweep`)."""
