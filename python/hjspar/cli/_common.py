"""What every command line shares: an ordinary mistake is one line on stderr and exit status 2."""

from __future__ import annotations

import sys

__all__ = ["USAGE_ERRORS", "report_error"]

# what a CLI answers with a one-line message (a bug still shows its traceback)
USAGE_ERRORS = (ValueError, OSError)


def report_error(prog: str, err: BaseException) -> int:
    """Prints ``prog: error: ...`` on one line, naming the file of an OSError; returns 2."""
    if isinstance(err, OSError) and err.filename is not None:
        message = f"{err.filename}: {err.strerror or err}"
    else:
        message = str(err)
    print(f"{prog}: error: {' '.join(message.split())}", file=sys.stderr)
    return 2
