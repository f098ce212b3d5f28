"""``python -m swarmpath``."""

import sys

from swarmpath.cli import main

sys.exit(main())
