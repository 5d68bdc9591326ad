"""``python -m hstraj``: the ``hstraj`` command line."""

import sys

from hstraj.cli import main

if __name__ == "__main__":  # pragma: no cover - exercised through a subprocess
    sys.exit(main())
