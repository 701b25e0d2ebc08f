"""``python -m swarmsync`` runs the command line."""

from swarmsync.cli import app

app()
