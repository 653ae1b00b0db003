"""``python -m oiio_plugins``: the ``reshadow`` command line."""

import sys

from .cli import main

sys.exit(main())
