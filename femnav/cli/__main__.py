"""``python -m femnav.cli``: the same command line as ``femnav``."""

import sys

from ._main import main

sys.exit(main())
