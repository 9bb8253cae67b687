"""``python -m femdem_protocol`` is the ``femdem`` command."""

from .cli import main

main()
