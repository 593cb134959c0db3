"""Glue for the thin entry points: one-line errors and exit code 2 instead of tracebacks,
unique run folders, outputs checked before work and written atomically."""

from __future__ import annotations

import functools
import logging
import os
import sys
import warnings
from contextlib import contextmanager
from pathlib import Path

from hydra.errors import HydraException
from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from act2comm.allocator import keep_freed_memory
from act2comm.config import explain
from act2comm.envs import env_from_config
from act2comm.errors import Act2CommError

# ${pid:} in the run folders' names (conf/train.yaml): two runs started in the same second
# get folders of their own; cached, so every job of a sweep resolves the parent's value
OmegaConf.register_new_resolver("pid", os.getpid, replace=True, use_cache=True)
SMALL_MDP_STATES = 4  # the mu = 6 search's flip gains cost 4^mu |S|^2 per step: <= 2^16 here


def small_mdp(env, if_small, otherwise):
    """``${small_mdp:${env},A,B}``: A where the run's MDP has at most ``SMALL_MDP_STATES``
    states, else B (the trade-off recipe's block size and codes per start state)."""
    try:
        mdp = env_from_config(OmegaConf.to_container(env, resolve=True))
    except Act2CommError:  # a bad env: building the run's problem says what is wrong with it
        return otherwise
    return if_small if mdp.n_states <= SMALL_MDP_STATES else otherwise


OmegaConf.register_new_resolver("small_mdp", small_mdp, replace=True)
_task_started = False


def _warn_line(message, category, filename, lineno, file=None, line=None):
    print(f"warning: {message}", file=sys.stderr)


class _LightningNoise(logging.Filter):
    """Drops Lightning's advert for its cloud logger and its "`Trainer.fit` stopped:
    `max_steps=N` reached" (N counts optimizer steps, several per iteration; the run's own
    "done: iterations = ..." line says where it ended)."""

    NOISE = ("💡 Tip:", "`Trainer.fit` stopped: `max_steps=")

    def filter(self, record: logging.LogRecord) -> bool:
        return not str(record.msg).startswith(self.NOISE)


def quiet_lightning() -> None:
    """Install :class:`_LightningNoise` where Lightning's rank-zero messages are logged."""
    for name in ("lightning.pytorch.utilities.rank_zero", "lightning.fabric.utilities.rank_zero"):
        logger = logging.getLogger(name)
        if not any(isinstance(f, _LightningNoise) for f in logger.filters):
            logger.addFilter(_LightningNoise())


def exit_on_error(fn):
    """Run ``fn`` (with freed memory kept, :mod:`act2comm.allocator`); an Act2CommError (bad
    MDP, config or input) prints ``error: ...``, exits 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        global _task_started
        _task_started = True
        keep_freed_memory()
        warnings.showwarning = _warn_line
        # a deprecation inside Lightning's use of torch's pytree, not ours to fix
        warnings.filterwarnings("ignore", message=".*LeafSpec.*")
        try:
            return fn(*args, **kwargs)
        except Act2CommError as e:
            print(f"error: {e}", file=sys.stderr)
            sys.exit(2)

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
    except SystemExit as e:
        if e.code == 1 and not _task_started:
            sys.exit(2)
        raise
    finally:
        if saved is None:
            os.environ.pop("HYDRA_FULL_ERROR", None)
        else:
            os.environ["HYDRA_FULL_ERROR"] = saved


def composition_error(error: Exception, schema) -> str:
    """What Hydra refused, in one line: the setting and the value for a typed one, else the
    first lines of Hydra's and OmegaConf's messages."""
    cause = error if isinstance(error, OmegaConfBaseException) else error.__cause__
    if isinstance(cause, OmegaConfBaseException) and schema is not None:
        return explain(cause, schema)
    lines = [str(error).strip().splitlines()[0]]
    if cause is not None and str(cause).strip():
        lines.append(str(cause).strip().splitlines()[0])
    return " ".join(lines)


def prepare_output(path: str | Path) -> Path:
    """Check, before any work, that ``path`` can be written (its folder made if needed)."""
    out = Path(path)
    if out.is_dir():
        raise Act2CommError(f"output: {out} is a folder, not a file")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        probe = out.parent / f".{out.name}.{os.getpid()}.probe"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        raise Act2CommError(f"output: cannot write {out} ({e.strerror or e})") from None
    return out


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to a temporary file beside ``path``, then rename it into place: a
    reader never sees half a file, and a crash leaves the old one."""
    tmp = path.parent / f".{path.name}.{os.getpid()}.tmp"
    tmp.write_text(text)
    os.replace(tmp, path)


def threads_for(requested: int | None, jobs: int = 1) -> int:
    """torch threads for one job: ``requested``, else ``OMP_NUM_THREADS`` if set, else the
    cores this process may use divided among ``jobs`` jobs running at once (a joblib sweep
    or CPU DDP), at least one."""
    if requested is not None:
        return int(requested)
    if os.environ.get("OMP_NUM_THREADS", "").isdigit() and int(os.environ["OMP_NUM_THREADS"]):
        return int(os.environ["OMP_NUM_THREADS"])
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, (cores or 1) // max(1, jobs))
