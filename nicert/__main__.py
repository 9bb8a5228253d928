"""``python -m nicert``."""

import sys

from nicert.cli import main

sys.exit(main())
