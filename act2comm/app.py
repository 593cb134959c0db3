"""Glue for the thin entry points: one-line errors and exit code 2 instead of tracebacks."""

from __future__ import annotations

import functools
import sys
import warnings

from act2comm.errors import Act2CommError


def _warn_line(message, category, filename, lineno, file=None, line=None):
    print(f"warning: {message}", file=sys.stderr)


def exit_on_error(fn):
    """Run ``fn``; an Act2CommError (bad MDP, config or input) prints ``error: ...``, exits 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        warnings.showwarning = _warn_line
        # a deprecation inside Lightning's use of torch's pytree, not ours to fix
        warnings.filterwarnings("ignore", message=".*LeafSpec.*")
        try:
            return fn(*args, **kwargs)
        except Act2CommError as e:
            print(f"error: {e}", file=sys.stderr)
            sys.exit(2)

    return wrapper
