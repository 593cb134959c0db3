"""What a user watches: the progress bar in iterations and the f_U-vs-pi figure."""

from __future__ import annotations

import lightning as L
from lightning.pytorch.callbacks import TQDMProgressBar


class IterationProgressBar(TQDMProgressBar):
    """The progress bar counts Act2Comm iterations: Lightning's steps are optimizer steps,
    s_in + 3 of them per iteration (SPEC 2b)."""

    def __init__(self, steps_per_iteration: int):
        super().__init__()
        self.steps_per_iteration = steps_per_iteration

    @property
    def total_train_batches(self) -> int:
        return (self.trainer.max_steps - self.trainer.global_step) // self.steps_per_iteration


class PolicyFigure(L.Callback):
    """At each validation, the hard frequencies f_U(x|s) of the played codewords next to the
    target policy pi(x|s), as a figure in TensorBoard."""

    def on_validation_epoch_end(self, trainer: L.Trainer, module) -> None:
        if trainer.logger is None or not hasattr(trainer.logger.experiment, "add_figure"):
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
        trainer.logger.experiment.add_figure("val/policy", fig, int(module.iteration))
        plt.close(fig)
