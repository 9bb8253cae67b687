"""femdem studies: what the library is measured with, kept out of the library.

The paper's reproductions (:mod:`femdem_studies.reproduce`: biaxial §3, concrete §4), the concrete
specimen studies they run (:mod:`femdem_studies.concrete`), the hard numerical cases
(:mod:`femdem_studies.hard`), the accuracy study (:mod:`femdem_studies.accuracy`) and the benchmarks
(:mod:`femdem_studies.bench`: dem, service, accuracy, hard).  The studies compute and record numbers;
their pass/fail criteria live in the tests (``tests/hard``, ``tests/concrete``, ``tests/macro``).

The command line (``femdem bench NAME``, ``femdem reproduce NAME``) is :mod:`femdem_studies.cli`,
registered under the entry-point group ``femdem.commands``.  This package depends on femdem_protocol,
femdem_rve and femdem_macro; none of them imports it.
"""
