"""``python -m vision_submaps`` runs the command-line interface."""

from .cli import main

main()
