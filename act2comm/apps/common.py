"""Glue for the entry points: one-line errors and exit code 2 instead of tracebacks."""

from __future__ import annotations

import argparse
import functools
import os
import sys
import warnings
from contextlib import contextmanager

from hydra.errors import HydraException
from omegaconf.errors import OmegaConfBaseException

from act2comm.config import composition_error
from act2comm.errors import Act2CommError
from act2comm.runtime.allocator import keep_freed_memory

_task_started = False


def _warn_line(message, category, filename, lineno, file=None, line=None):
    print(f"warning: {message}", file=sys.stderr)


class ArgumentParser(argparse.ArgumentParser):
    """argparse whose errors (a missing or malformed argument) are an Act2CommError: one
    line ``error: ...`` and exit code 2 under :func:`exit_on_error`, without the usage."""

    def error(self, message: str):
        raise Act2CommError(message)


def quiet_broken_pipe():
    """``| head``: the reader has what it wanted, so the rest goes nowhere and the exit is 0
    (Python's documented way: stdout pointed at devnull, so its flush at exit cannot fail)."""
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    sys.exit(0)


def exit_on_error(fn=None, *, keep_memory: bool = True):
    """Run ``fn`` (with freed memory kept, :mod:`act2comm.runtime.allocator`, unless
    ``keep_memory`` is false: the caller decides); an Act2CommError (bad MDP, config or
    input) prints ``error: ...``, exits 2. ``@exit_on_error`` or
    ``@exit_on_error(keep_memory=False)``."""
    if fn is None:
        return functools.partial(exit_on_error, keep_memory=keep_memory)

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        global _task_started
        _task_started = True
        if keep_memory:
            keep_freed_memory()
        warnings.showwarning = _warn_line
        # a deprecation inside Lightning's use of torch's pytree, not ours to fix
        warnings.filterwarnings("ignore", message=".*LeafSpec.*")
        try:
            result = fn(*args, **kwargs)
            sys.stdout.flush()  # a closed pipe shows here, not at the interpreter's exit
            return result
        except Act2CommError as e:
            print(f"error: {e}", file=sys.stderr)
            sys.exit(2)
        except BrokenPipeError:
            quiet_broken_pipe()

    return wrapper


@contextmanager
def hydra_exit_codes(schema=None):
    """A bad command line (a value of the wrong type, an unknown key, a malformed override),
    which Hydra finds while it composes the config, becomes one ``error: ...`` line (in the
    words of :func:`act2comm.config.explain` for the dataclass ``schema``) and exit code 2,
    as for every other bad input. A failure inside the task, once it started, keeps its
    code."""
    saved = os.environ.get("HYDRA_FULL_ERROR")
    os.environ["HYDRA_FULL_ERROR"] = "1"  # Hydra raises what it finds, so it is ours to report
    try:
        yield
    except (HydraException, OmegaConfBaseException) as e:
        if _task_started:
            raise
        print(f"error: {composition_error(e, schema)}", file=sys.stderr)
        sys.exit(2)
    except BrokenPipeError:  # Hydra's --help into | head
        quiet_broken_pipe()
    except SystemExit as e:
        if e.code == 1 and not _task_started:
            sys.exit(2)
        raise
    finally:
        if saved is None:
            os.environ.pop("HYDRA_FULL_ERROR", None)
        else:
            os.environ["HYDRA_FULL_ERROR"] = saved
