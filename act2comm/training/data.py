"""Messages and channel state for training (the design card's DataModule).

Training batches are B uniformly random k-bit messages. Iteration i's messages are a pure
function of (seed, rank, i): Lightning's loader fetches a batch ahead of the one being
trained, so a generator read by the loader would be one batch ahead in every checkpoint and a
resumed run would skip a batch. The DataModule also holds the channel's generator (read only
inside the training step) and the B slot states: in continuous operation slot b's next
message starts where its last one ended, in ``reset`` mode every message starts in the
initial state. The iteration count, the channel generator and the slots are part of the
checkpoint, so a resumed run continues the very same streams. Under DDP each process draws
its own streams (rank 0 keeps the seeded channel generator, the others are offset from it).
"""

from __future__ import annotations

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, IterableDataset

from act2comm.errors import ConfigError

MODES = ("continuous", "reset")


class _RandomMessages(IterableDataset):
    def __init__(self, data: MessageDataModule):
        self.data = data

    def __iter__(self):
        i = self.data.iterations_done  # a resumed run's iterator starts where it stopped
        while True:
            yield self.data.messages(i)
            i += 1


class MessageDataModule(L.LightningDataModule):
    def __init__(
        self,
        k: int,
        batch_size: int,
        initial_state: int,
        seed: int,
        mode: str = "continuous",
        val_messages: int = 4096,
        val_batch_size: int = 1024,
        iterations_done: int = 0,
    ):
        super().__init__()
        if mode not in MODES:
            raise ConfigError(f"data.mode must be one of {MODES}, got {mode!r}")
        if batch_size < 1 or val_messages < 1 or val_batch_size < 1:
            raise ConfigError(
                "data.batch_size, data.val_messages and data.val_batch_size must be >= 1"
            )
        self.k, self.batch_size, self.mode = k, batch_size, mode
        self.initial_state, self.seed = initial_state, seed
        self.val_messages, self.val_batch_size = val_messages, val_batch_size
        self.iterations_done = iterations_done  # iterations trained: the next one's index
        self.channel_generator = torch.Generator().manual_seed(seed + 10_000)
        self.slots = torch.full((batch_size,), initial_state, dtype=torch.long)

    @property
    def rank(self) -> int:
        return self.trainer.global_rank if self.trainer is not None else 0

    def setup(self, stage: str) -> None:
        """Under DDP every process draws its own messages and channel noise."""
        if self.rank:
            self._offset_generators()

    def _offset_generators(self) -> None:
        gen = self.channel_generator
        base = int(torch.randint(0, 2**62, (1,), generator=gen))
        gen.manual_seed(base + self.rank)

    def messages(self, iteration: int) -> torch.Tensor:
        """Iteration ``iteration``'s messages (B, k), the same whenever they are drawn."""
        seed = np.random.SeedSequence([self.seed, self.rank, iteration]).generate_state(1)[0]
        gen = torch.Generator().manual_seed(int(seed))
        return torch.randint(0, 2, (self.batch_size, self.k), generator=gen)

    def sample_messages(self) -> torch.Tensor:
        """The next iteration's messages."""
        return self.messages(self.iterations_done)

    def advance(self, end_states: torch.Tensor) -> None:
        """After an iteration: count it, and move the slots on (continuous mode) or keep
        them (reset)."""
        self.iterations_done += 1
        if self.mode == "continuous":
            self.slots = end_states.clone()

    def train_dataloader(self) -> DataLoader:
        return DataLoader(_RandomMessages(self), batch_size=None)

    def val_dataloader(self) -> DataLoader:
        gen = torch.Generator().manual_seed(self.seed + 20_000)  # the same set every time
        bits = torch.randint(0, 2, (self.val_messages, self.k), generator=gen)
        return DataLoader(bits, batch_size=self.val_batch_size)

    def state_dict(self) -> dict:
        return {
            "slots": self.slots.clone(),
            "iterations_done": self.iterations_done,
            "channel_generator": self.channel_generator.get_state(),
        }

    def load_state_dict(self, state: dict) -> None:
        """A checkpoint from before the counted stream (no ``iterations_done``) keeps the
        count given to the constructor (the module's iteration)."""
        self.slots = state["slots"].clone()
        self.iterations_done = int(state.get("iterations_done", self.iterations_done))
        self.channel_generator.set_state(state["channel_generator"])
        if self.rank:  # a checkpoint holds rank 0's streams: the other ranks move off them
            self._offset_generators()
