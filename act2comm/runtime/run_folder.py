"""A Hydra app's run folder: ``config.yaml`` (the resolved config, beside Hydra's hidden
``.hydra/``), ``NAME.log`` (a copy of every line the console shows: the memory and expected
time lines, warnings, the summary) and, for a run refused before it began, no folder at all.

Hydra's own job log (``hydra/job_logging``) only holds what goes through Python's root logger,
which the apps do not use; the console copy here replaces it (conf/train.yaml and
conf/evaluate.yaml set it to ``none``)."""

from __future__ import annotations

import io
import logging
import re
import shutil
import sys
from contextlib import contextmanager
from pathlib import Path

import yaml
from hydra.core.hydra_config import HydraConfig

from act2comm.errors import Act2CommError

RECORDS = {".hydra", "config.yaml"}  # what a run folder holds before its run does anything
_EXISTING: set[Path] = set()  # run folders named on the command line that existed before it


def note_existing_run_dirs(argv: list[str]) -> None:
    """Before Hydra makes the run folder: remember a ``hydra.run.dir=PATH`` that already
    exists, so that a refused run never removes a folder it did not make (the default
    folders carry the time and the process id, so they are always new)."""
    for arg in argv:
        key, sep, value = arg.partition("=")
        if sep and key.lstrip("+") == "hydra.run.dir" and Path(value).exists():
            _EXISTING.add(Path(value).resolve())


ESCAPES = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")  # a terminal's cursor moves (tqdm's nested bars)
BAR = re.compile(r"\|\s*\d+/(\d+|\?)\s*\[")  # tqdm's "| 3/600 [" part


class ConsoleCopy(io.TextIOBase):
    """A text stream that writes to the console and copies whole lines to a log file. A
    progress bar redraws its line with carriage returns: the file keeps a bar's line only
    once it is full (its last state, e.g. the code search's final J), without the cursor
    moves."""

    def __init__(self, console, log):
        self.console, self.log, self._line = console, log, ""

    def write(self, text: str) -> int:
        self.console.write(text)
        self._line += text
        *lines, self._line = self._line.split("\n")
        for line in lines:
            self._keep(line)
        return len(text)

    def _keep(self, line: str) -> None:
        line = ESCAPES.sub("", line.rsplit("\r", 1)[-1]).rstrip()
        if line and (not BAR.search(line) or "100%|" in line):
            self.log.write(line + "\n")

    def flush(self) -> None:
        self.console.flush()
        self.log.flush()

    def close_line(self) -> None:
        """The unfinished line, as it stands."""
        self._keep(self._line)
        self._line = ""

    def isatty(self) -> bool:
        return self.console.isatty()

    def fileno(self) -> int:
        return self.console.fileno()

    @property
    def encoding(self):
        return getattr(self.console, "encoding", "utf-8")


@contextmanager
def console_copied_to(path: Path):
    """sys.stdout, sys.stderr and the logging handlers that write to them (Lightning's, bound
    to the streams as they were at its import) copy their lines to ``path`` (appended: a
    resumed run's log goes on)."""
    with open(path, "a", buffering=1) as log:
        streams = {id(sys.stdout): ConsoleCopy(sys.stdout, log)}
        streams[id(sys.stderr)] = ConsoleCopy(sys.stderr, log)
        saved = sys.stdout, sys.stderr
        handlers = [
            (h, h.stream) for h in _stream_handlers() if id(getattr(h, "stream", None)) in streams
        ]
        sys.stdout, sys.stderr = streams[id(saved[0])], streams[id(saved[1])]
        for handler, stream in handlers:
            handler.setStream(streams[id(stream)])
        try:
            yield
        finally:
            for handler, stream in handlers:
                handler.setStream(stream)
            sys.stdout, sys.stderr = saved
            for copy in streams.values():
                copy.close_line()


def _stream_handlers() -> list[logging.StreamHandler]:
    loggers = [logging.getLogger()] + [
        logger
        for logger in logging.Logger.manager.loggerDict.values()
        if isinstance(logger, logging.Logger)
    ]
    return [
        h
        for logger in loggers
        for h in logger.handlers
        if type(h) is logging.StreamHandler  # not a FileHandler
    ]


@contextmanager
def run_folder(config: dict, log_name: str, rank: int = 0):
    """The Hydra app's run folder around its task: the resolved ``config`` at
    ``config.yaml``, the console copied to ``LOG_NAME.log``; a task refused (an
    Act2CommError) in a folder that held nothing of a run removes the folder (and the
    date folder above it, when that is left empty). Nothing is written where Hydra keeps
    no records (``hydra.output_subdir: null``, as the baseline sweeps set) or on DDP's
    other ranks."""
    hc = HydraConfig.get()
    out = Path(hc.runtime.output_dir)
    if hc.output_subdir is None or rank > 0:
        yield out
        return
    fresh = out.resolve() not in _EXISTING and all(
        p.name in RECORDS or p.suffix == ".log" and not p.stat().st_size for p in out.iterdir()
    )
    try:
        with console_copied_to(out / f"{log_name}.log"):
            if fresh:  # a folder that holds a run keeps that run's config
                (out / "config.yaml").write_text(yaml.safe_dump(config, sort_keys=False))
            yield out
    except Act2CommError:
        if fresh:
            _remove(out)
        raise


def _remove(out: Path) -> None:
    """``out`` and the folders above it that it leaves empty, up to the working folder."""
    shutil.rmtree(out, ignore_errors=True)
    cwd = Path.cwd().resolve()
    for parent in list(out.resolve().parents)[:3]:  # outputs/eval/DATE at most
        if parent == cwd or cwd not in parent.parents or any(parent.iterdir()):
            break
        parent.rmdir()
