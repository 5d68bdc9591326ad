"""``python -m hstraj``: the ``hstraj`` command line."""

import sys

if __name__ == "__main__":  # pragma: no cover - exercised through a subprocess
    try:  # an interrupt while the command line loads is one line too, not a traceback
        from hstraj.cli import main
    except KeyboardInterrupt:
        sys.stderr.write("hstraj: interrupted; no partial file was left behind\n")
        sys.exit(130)
    sys.exit(main())
