"""``python -m roadpipe`` runs the command line."""
import sys

from roadpipe.applications.cli import main

sys.exit(main())
