"""``python -m stratopt`` runs the command line."""

from stratopt.cli import main

main()
