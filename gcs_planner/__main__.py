"""``python -m gcs_planner`` runs the CLI."""

import sys

from .cli import main

sys.exit(main())
