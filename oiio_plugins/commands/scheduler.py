"""``--scheduler ADDRESS``: run the frames of a sequence on a Dask cluster.

Only the flag is declared here (the frames run in :mod:`oiio_plugins._dask`);
nothing of Dask is imported until a command line names a scheduler.
"""

from __future__ import annotations

from .._registry import command

command(
    "--scheduler",
    metavars=("ADDRESS",),
    kind="flag",
    options=(),
    section="Frame sequences",
    help="Run the frames on a dask.distributed cluster, one task per frame: "
    "tcp://HOST:8786 (a running scheduler), a scheduler file (.json), or "
    "local:N (N worker processes here); workers read and write the paths "
    "themselves (needs reshadow[dask])",
)("scheduler")
