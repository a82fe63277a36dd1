"""``python -m boundtrack.cli``: the ``boundtrack`` command."""

import sys

from .main import main

sys.exit(main())
