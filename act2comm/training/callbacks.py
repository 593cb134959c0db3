"""What a user watches: the progress bar in iterations, the f_U-vs-pi figure and one message
going through."""

from __future__ import annotations

import copy
import signal
import time
from pathlib import Path

import lightning as L
from lightning.pytorch.callbacks import Checkpoint, ModelCheckpoint, TQDMProgressBar
from lightning.pytorch.utilities import rank_zero_info, rank_zero_warn


class IterationProgressBar(TQDMProgressBar):
    """The progress bar counts Act2Comm iterations (one training batch each) over the whole
    budget: Lightning's steps are optimizer steps, s_in + 3 of them per iteration in the
    paper's setting. A resumed run's bar starts at the iteration it resumed from, and its
    ETA comes from the resumed part's own rate."""

    @property
    def total_train_batches(self) -> int:
        return self.trainer.lightning_module.config.iterations

    def on_train_epoch_start(self, trainer: L.Trainer, *args) -> None:
        super().on_train_epoch_start(trainer, *args)
        bar, done = self.train_progress_bar, int(trainer.lightning_module.iteration)
        bar.initial = bar.n = done
        bar.set_description("iteration")

    def on_train_batch_end(self, trainer: L.Trainer, module, outputs, batch, batch_idx) -> None:
        super().on_train_batch_end(trainer, module, outputs, batch, int(module.iteration) - 1)


class WallTimeEstimate(L.Callback):
    """Prints the run's expected wall time at its start, from the rate of ``probe``
    iterations after the first ``warmup`` (of this process: a resumed run counts from where
    it resumed; the first iterations ran 3-4x slower than the rest on catch_ball), and
    again after its first validation, with the validations still due at that one's cost;
    both with the time already spent since the fit started (a warm start's code search and
    fit run before the first iteration)."""

    def __init__(self, probe: int = 3, warmup: int = 2):
        self.probe, self.warmup, self._seen, self._clock = probe, warmup, 0, 0.0
        self._fit_started, self._rated = 0.0, ""
        self._per_iteration: float | None = None
        self._validation_started: float | None = None

    def on_fit_start(self, trainer: L.Trainer, module) -> None:
        self._fit_started = time.monotonic()  # the callbacks' hook runs before the module's

    def on_train_start(self, trainer: L.Trainer, module) -> None:
        self._seen, self._clock, self._per_iteration = 0, time.monotonic(), None

    def on_train_batch_end(self, trainer: L.Trainer, module, outputs, batch, batch_idx) -> None:
        self._seen += 1
        if self._seen == self.warmup:
            self._clock = time.monotonic()
        if self._seen == self.warmup + self.probe:
            self._per_iteration = (time.monotonic() - self._clock) / self.probe
            self._rated = f"iterations {self.warmup + 1}-{self._seen}"
            self._report(module, 0.0, "validations not counted yet")

    def on_validation_start(self, trainer: L.Trainer, module) -> None:
        self._validation_started = time.monotonic()
        if self._per_iteration is not None:  # the rate of every iteration since the warm-up
            done = self._seen - self.warmup
            self._per_iteration = (self._validation_started - self._clock) / done
            self._rated = f"iterations {self.warmup + 1}-{self._seen}"

    def on_validation_end(self, trainer: L.Trainer, module) -> None:
        if self._per_iteration is None or self._validation_started is None:
            return
        seconds, self._validation_started = time.monotonic() - self._validation_started, None
        config = module.config
        due = (config.iterations - int(module.iteration)) // config.val_every
        self._report(module, (due + 1) * seconds, f"{due + 1} validations of {seconds:.1f} s")
        self._per_iteration = None  # once

    def _report(self, module, extra: float, what: str) -> None:
        left = module.config.iterations - int(module.iteration)
        minutes = (self._per_iteration * left + extra) / 60
        spent = (time.monotonic() - self._fit_started) / 60
        rank_zero_info(
            f"expected wall time: {minutes:.1f} min more, {spent + minutes:.1f} min in all "
            f"({spent:.1f} min spent; {left} iterations at {self._per_iteration:.2f} s, the "
            f"rate of {self._rated}; {what})"
        )


class BestCheckpoint(ModelCheckpoint):
    """``best.ckpt`` that survives a moved run folder. Lightning forgets the best score when
    the checkpoint's dirpath differs from this run's, and the next validation, however bad,
    then overwrites ``best.ckpt``. Here, if this run's folder holds ``best.ckpt`` (the folder
    was moved or copied whole), the best score is kept and points at it; if it does not,
    the run says that its ``best.ckpt`` counts only the validations from the resume on.
    Its state key is ModelCheckpoint's, so older checkpoints resume into it."""

    @property
    def state_key(self) -> str:
        """ModelCheckpoint's key, so checkpoints of either class resume into the other."""
        return "ModelCheckpoint" + super().state_key.removeprefix(type(self).__qualname__)

    def _file(self, name: str) -> Path:
        return Path(self.dirpath) / f"{name}{self.FILE_EXTENSION}"

    def setup(self, trainer: L.Trainer, pl_module, stage: str) -> None:
        super().setup(trainer, pl_module, stage)
        # last.ckpt is this run's (RunCheckpoint writes it too, between validations): it is
        # overwritten, never versioned as last-v1.ckpt beside it
        self.last_model_path = str(self._file(self.CHECKPOINT_NAME_LAST))

    def load_state_dict(self, state_dict: dict) -> None:
        saved, here = state_dict.get("dirpath", self.dirpath), self.dirpath
        best = self._file(self.filename)
        kept = best.is_file() and state_dict.get("best_model_score") is not None
        if saved != here and not kept:
            rank_zero_warn(
                f"{best} is not here (the checkpoint's run was in {saved}): best.ckpt counts "
                "only the validations from this resume on"
            )
            self.best_model_path = ""
        else:
            if saved != here:  # the folder moved whole: its best.ckpt and score stand
                path = str(best)
                state_dict = {
                    **state_dict,
                    "dirpath": here,
                    "best_model_path": path,
                    "kth_best_model_path": path,
                    "best_k_models": {path: state_dict["best_model_score"]},
                }
            super().load_state_dict(state_dict)
        self.last_model_path = str(self._file(self.CHECKPOINT_NAME_LAST))  # as in setup


class RunStopped(Exception):
    """Training stopped on Ctrl-C or SIGTERM, after saving ``last.ckpt``."""


class RunCheckpoint(Checkpoint):
    """``last.ckpt`` between validations, every ``minutes`` of wall time; and a graceful
    stop on Ctrl-C or SIGTERM: the iteration under way finishes, ``last.ckpt`` is saved and
    :class:`RunStopped` ends the run (a second Ctrl-C interrupts at once).

    A save holds iteration i's state as it stood at the end of its training batch, which
    Lightning's loops resume from exactly (they count that batch done and go on with the
    next one), but it is written only once the iteration's curve points are on disk:
    Lightning logs a batch's metrics after the callbacks' ``on_train_batch_end``, so a save
    written there and a kill before the logging left a resumed run without iteration i's
    points (the resume purges the events after i). The state is taken at the batch's end
    and written at the next batch's start; an iteration that validates is taken and written
    at the validation's end instead (after best.ckpt's update: Lightning runs checkpoint
    callbacks last, in their order), which the loops resume from without validating again.

    The stop is not Lightning's ``should_stop``: that validates the weights on the spot, a
    validation (and a best.ckpt candidate) the same run never stopped would not have."""

    def __init__(self, path: Path, minutes: float | None):
        self.path, self.seconds = Path(path), None if minutes is None else 60.0 * minutes
        self.stop_signal: int | None = None
        self.saved_since_signal = False  # last.ckpt holds the state the stop leaves
        self._last = time.monotonic()
        self._previous: dict = {}
        self._held: dict | None = None  # a state taken, not written yet

    def on_train_start(self, trainer: L.Trainer, module) -> None:
        """Installed after Lightning's own SIGTERM handler, which would raise mid-step."""
        self._last = time.monotonic()
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._on_signal)

    def teardown(self, trainer: L.Trainer, module, stage: str) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous = {}

    def _on_signal(self, signum, frame) -> None:
        if self.stop_signal is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt  # the second Ctrl-C
        self.stop_signal = signum

    def _take(self, trainer: L.Trainer) -> None:
        # Trainer.save_checkpoint's two halves (dump, write), split in time; a copy, as the
        # state dicts hand out the live tensors
        self._held = copy.deepcopy(trainer._checkpoint_connector.dump_checkpoint(False))

    def _write(self, trainer: L.Trainer) -> None:
        trainer.strategy.save_checkpoint(self._held, self.path)  # atomic (fsspec transaction)
        trainer.strategy.barrier("RunCheckpoint")
        self._held, self._last = None, time.monotonic()
        self.saved_since_signal = self.stop_signal is not None

    def on_train_batch_end(self, trainer: L.Trainer, module, outputs, batch, batch_idx) -> None:
        due = self.seconds is not None and time.monotonic() - self._last >= self.seconds
        # under DDP every rank saves (a save ends in a barrier) and stops as soon as one
        # rank's clock or signal asks: ranks that decided alone left the others waiting
        agree = trainer.strategy.reduce_boolean_decision
        due, stop = agree(due, all=False), agree(self.stop_signal is not None, all=False)
        if stop and self.stop_signal is None:
            self.stop_signal = signal.SIGTERM  # another rank's
        if due or stop:
            self._take(trainer)

    def on_validation_end(self, trainer: L.Trainer, module) -> None:
        if self._held is not None:  # this iteration's validation (fit writes all it holds)
            self._take(trainer)
            self._write(trainer)

    def on_train_end(self, trainer: L.Trainer, module) -> None:
        if self._held is not None:  # the last iteration's
            self._write(trainer)

    def on_train_batch_start(self, trainer: L.Trainer, module, batch, batch_idx) -> None:
        """The stop comes before the next step: the last one is logged (and validated, if
        due) as in a run never stopped, and its state is written. A signal that came after
        the last save (or before the first iteration) lets one more iteration run and be
        saved, so the resume command printed always names a checkpoint of this state."""
        if self._held is not None:
            self._write(trainer)
        if self.stop_signal is not None and self.saved_since_signal:
            raise RunStopped(f"stopped by signal {self.stop_signal}")


def _tensorboard(trainer: L.Trainer):
    """The TensorBoard writer on rank 0, or None (no logger, another logger, other ranks)."""
    logger = trainer.logger
    if not trainer.is_global_zero or logger is None:
        return None
    return logger.experiment if hasattr(logger.experiment, "add_figure") else None


class PolicyFigure(L.Callback):
    """At each validation, the hard frequencies f_U(x|s) of the played codewords next to the
    target policy pi(x|s), as a figure in TensorBoard."""

    def on_validation_epoch_end(self, trainer: L.Trainer, module) -> None:
        board = _tensorboard(trainer)
        if board is None:
            return
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        f_U, pi = module.val_frequencies.cpu().numpy(), module.target.cpu().numpy()
        fig, axes = plt.subplots(1, 2, figsize=(6, 1.5 + 0.18 * len(pi)), sharey=True)
        for ax, m, title in ((axes[0], pi, "target pi(x|s)"), (axes[1], f_U, "played f_U(x|s)")):
            im = ax.imshow(m, vmin=0, vmax=1, cmap="viridis", aspect="auto")
            ax.set_title(title, fontsize=9)
            ax.set_xlabel("action x")
        axes[0].set_ylabel("state s")
        fig.colorbar(im, ax=axes, shrink=0.8)
        board.add_figure("val/policy", fig, int(module.iteration))
        plt.close(fig)


class MessageFigure(L.Callback):
    """At each validation, one random message sent step by step through the plug-in API,
    drawn as the states over time with the actions and the bits decoded (``val/message``)."""

    def on_validation_epoch_end(self, trainer: L.Trainer, module) -> None:
        board = _tensorboard(trainer)
        if board is None:
            return
        from act2comm.viz.trace import plt, send_one, trace_figure

        iteration = int(module.iteration)
        fig = trace_figure(send_one(module.scheme(), seed=iteration), module.mdp)
        board.add_figure("val/message", fig, iteration)
        plt.close(fig)
