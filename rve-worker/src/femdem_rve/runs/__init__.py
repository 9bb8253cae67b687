"""Pure-DEM scene runs: the scene runners that ``femdem run`` and the API find through the
entry-point group ``femdem.scene_runners`` (:mod:`femdem_protocol.runs`).

- :mod:`.rve`: a periodic cell along a biaxial (servo) or strain-path loading (``biaxial``,
  ``strain-path``);
- :mod:`.specimen`: a bounded specimen between platens (``uniaxial-platen``);
- :mod:`.vtk`: discs and contacts as VTU (also for a two-scale run's chosen Gauss points);
- :mod:`.figures`: a specimen run's own figures (stress-strain, fracture map).

Importing this package needs meshio (and matplotlib for figures): the ``runs`` extra of
femdem-rve; the worker never imports it.
"""
