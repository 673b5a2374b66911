"""``python -m linbtf.cli``."""

import sys

from . import main

sys.exit(main())
