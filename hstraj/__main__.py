"""``python -m hstraj`` and the ``hstraj`` script: the command line, one line on an interrupt.

This module imports nothing but `sys` until `run` is called, so that an interrupt while the
command line loads (argparse, logging, the output helpers) is caught here, not shown as a
traceback; `hstraj/__init__` guards its own few imports the same way.
"""

import sys


def run() -> int:
    """Load and run `hstraj.cli.main`; an interrupt at any point is one line and status 130."""
    try:
        from hstraj.cli import main

        return main()
    except KeyboardInterrupt:  # main handles its own; this is one while it loads or returns
        sys.stderr.write("hstraj: interrupted; no partial file was left behind\n")
        return 130


if __name__ == "__main__":  # pragma: no cover - exercised through a subprocess
    sys.exit(run())
