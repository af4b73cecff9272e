"""``python -m roadpipe`` runs the command line."""
import sys

from roadpipe.cli import main

sys.exit(main())
