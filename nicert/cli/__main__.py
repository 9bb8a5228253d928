"""``python -m nicert.cli``."""

import sys

from nicert.cli import main

sys.exit(main())
