"""``python -m femnav``: the same command line as ``femnav``."""

import sys

from .cli import main

sys.exit(main())
