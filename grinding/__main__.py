"""``python -m grinding``: the same as ``grinding-sim``."""

import sys

from grinding.cli import main

sys.exit(main())
