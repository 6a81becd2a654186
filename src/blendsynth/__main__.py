"""``python -m blendsynth`` runs the command line."""

from .cli import run

run()
