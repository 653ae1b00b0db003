"""``python -m oiio_plugins``: the ``reshadow`` command line."""

from .cli import console_main

# Guarded: --parallel-frames starts worker processes that import this module
if __name__ == "__main__":
    console_main()
