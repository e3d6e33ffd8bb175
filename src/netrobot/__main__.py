"""``python -m netrobot`` runs the command line."""

from netrobot.cli import main

main()
