"""``python -m femdem_studies bench|reproduce ...``: the studies' commands without the ``femdem`` CLI."""

from .cli import app

app()
