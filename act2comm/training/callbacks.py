"""What a user watches: the progress bar in iterations, the f_U-vs-pi figure and one message
going through."""

from __future__ import annotations

import lightning as L
from lightning.pytorch.callbacks import TQDMProgressBar


class IterationProgressBar(TQDMProgressBar):
    """The progress bar counts Act2Comm iterations (one training batch each): Lightning's
    steps are optimizer steps, s_in + 3 of them per iteration in the paper's setting (SPEC 2b)."""

    @property
    def total_train_batches(self) -> int:
        module = self.trainer.lightning_module
        return int(module.hparams.config["iterations"]) - int(module.iteration)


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

        f_U, pi = module.val_frequencies.numpy(), module.target.numpy()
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
        from act2comm.demo import plt, send_one, trace_figure
        from act2comm.evaluation.evaluate import NeuralScheme

        iteration = int(module.iteration)
        fig = trace_figure(send_one(NeuralScheme(module), seed=iteration), module.mdp)
        board.add_figure("val/message", fig, iteration)
        plt.close(fig)
