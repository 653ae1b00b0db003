"""``python -m oiio_plugins``: the ``reshadow`` command line."""

import sys

from .cli import main

# Guarded: --parallel-frames starts worker processes that import this module
if __name__ == "__main__":
    sys.exit(main())
