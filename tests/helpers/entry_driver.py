"""Runs many command lines of ``train.py`` / ``evaluate.py`` in one process, as a user would
type them (Hydra and all), and reports each one's exit code and output: the bad-input tests
would take minutes as one process each. Input on stdin, output on stdout, both JSON:
``[[script, [args...], {env...}], ...]`` -> ``[{"code", "stderr", "stdout"}, ...]``. Each
command line's output is what its own process would have written: Python's and, caught at
the file descriptors, what compiled code writes there."""

import contextlib
import io
import json
import os
import runpy
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


@contextlib.contextmanager
def _descriptors_caught():
    """What is written to file descriptors 1 and 2 during the block, as the pair the block
    gets (filled in once it ends)."""
    caught: list[str] = []
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        os.dup2(out.fileno(), 1)
        os.dup2(err.fileno(), 2)
        try:
            yield caught
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            for f in (out, err):
                f.seek(0)
                caught.append(f.read().decode(errors="replace"))


def run(script: str, args: list[str], env: dict) -> dict:
    import act2comm.apps.common

    act2comm.apps.common._task_started = False  # a fresh process would start with it unset
    saved = dict(os.environ)
    os.environ.update(env)
    sys.argv = [script, *args]
    out, err, code = io.StringIO(), io.StringIO(), 0
    with _descriptors_caught() as written:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                runpy.run_path(str(ROOT / script), run_name="__main__")
            except SystemExit as e:
                code = e.code if isinstance(e.code, int) else 1
            except BaseException as e:  # noqa: BLE001 -- a traceback is what the test looks for
                err.write(f"Traceback: {type(e).__name__}: {e}\n")
                code = -1
    os.environ.clear()
    os.environ.update(saved)
    return {
        "code": code,
        "stderr": err.getvalue() + written[1],
        "stdout": out.getvalue() + written[0],
    }


if __name__ == "__main__":
    cases = json.load(sys.stdin)
    results = [run(*case) for case in cases]
    json.dump(results, sys.__stdout__)
