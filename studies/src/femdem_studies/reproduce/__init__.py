"""The paper's reproductions of ``femdem reproduce NAME``: the biaxial test (:mod:`.biaxial`, §3 Fig. 2)
and the concrete specimens (:mod:`.concrete`, §4); :mod:`.commands` runs one under a progress bar."""
