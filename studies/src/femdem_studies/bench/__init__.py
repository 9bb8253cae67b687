"""The benchmarks of ``femdem bench NAME``: DEM engine speed (:mod:`.dem`), service overhead
(:mod:`.service`), accuracy against cost (:mod:`.accuracy`) and the hard cases at full size
(:mod:`.hard`); :mod:`.commands` runs one under a progress bar."""
