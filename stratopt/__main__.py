"""``python -m stratopt`` runs the command line."""

from stratopt.cli import run

run()
