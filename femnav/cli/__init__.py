"""The ``femnav`` command line (``femnav ...`` or ``python -m femnav ...``).

Modules here are private; this package's public names are the ones below.
"""

from ._main import (BACKENDS, EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_TERMINATED,
                    build_parser, main)

__all__ = ["main", "build_parser", "EXIT_BAD_INPUT", "EXIT_INTERNAL", "EXIT_INTERRUPTED",
           "EXIT_TERMINATED", "BACKENDS"]
