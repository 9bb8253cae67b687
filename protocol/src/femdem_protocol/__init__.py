"""femdem package."""

from importlib.metadata import version as _version

__version__ = _version("femdem-protocol")  # the repository's VERSION file, through the installed metadata
