"""``python -m swarmsync`` runs the command line."""

from swarmsync.cli import app

if __name__ == "__main__":  # (not when a spawned process imports it)
    app()
