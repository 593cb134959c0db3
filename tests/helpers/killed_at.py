"""Run by tests/test_training.py: ``train.py`` that dies as a kill -9 would (``os._exit``)
right after last.ckpt's callback has run at the end of iteration ``KILL_AT``'s training
batch, the moment before Lightning logs that iteration's curve points and runs its
validation. Usage: KILL_AT=i python tests/helpers/killed_at.py [train.py's overrides]"""

import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from act2comm.apps.train import run  # noqa: E402
from act2comm.training.callbacks import RunCheckpoint  # noqa: E402

AT = int(os.environ["KILL_AT"])
batch_end = RunCheckpoint.on_train_batch_end


def on_train_batch_end(self, trainer, module, *args) -> None:
    batch_end(self, trainer, module, *args)
    if int(module.iteration) == AT:
        os._exit(9)


RunCheckpoint.on_train_batch_end = on_train_batch_end

if __name__ == "__main__":
    run()
