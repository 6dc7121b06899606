"""``python -m dmeda_ctrl`` runs the ``dmeda`` command line."""

import sys

from .cli import main

sys.exit(main())
