"""Messages and the channel for training (the design card's DataModule).

Training batches are B uniformly random k-bit messages. Iteration i's messages are a pure
function of (seed, rank, i): Lightning's loader fetches a batch ahead of the one being
trained, so a generator read by the loader would be one batch ahead in every checkpoint and a
resumed run would skip a batch. The DataModule also holds the channel's generator (read only
inside the training step) and the B slot states: in continuous operation slot b's next
message starts where its last one ended, in ``reset`` mode every message starts in the
initial state. The iteration count, the channel generator and the slots are part of the
checkpoint, so a resumed run continues the very same streams. Under DDP each process draws
its own streams (rank 0 keeps the seeded channel generator, the others are offset from it),
and the checkpoint holds every rank's slots and generator.

The DataModule owns the EAS channel and its state, all on the CPU (the networks may be on a
GPU: what it hands to the module is on the encoder's device): the module sends through
:meth:`MessageDataModule.send` (and :meth:`~MessageDataModule.play` for bare codewords),
moves the slots on with :meth:`~MessageDataModule.advance`, and validates through
:meth:`~MessageDataModule.start_validation` and :meth:`~MessageDataModule.validation_send`,
whose slots and generator are the validation's own.
"""

from __future__ import annotations

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, IterableDataset

from act2comm.channel import EASChannel
from act2comm.coder.encoder import Encoder
from act2comm.coder.system import Transmission, burn_in, message_blocks, transmit
from act2comm.config import MODES
from act2comm.errors import ConfigError


def stream_seed(*keys: int) -> int:
    """A seed that is a pure function of ``keys`` (numpy's SeedSequence), for a stream of
    its own: one per (seed, rank, iteration) of messages, one per rank of validation noise."""
    return int(np.random.SeedSequence(list(keys)).generate_state(1)[0])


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
        channel: EASChannel,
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
        self.channel, self.k, self.batch_size, self.mode = channel, k, batch_size, mode
        self.initial_state, self.seed = initial_state, seed
        self.val_messages, self.val_batch_size = val_messages, val_batch_size
        self.iterations_done = iterations_done  # iterations trained: the next one's index
        self.channel_generator = torch.Generator().manual_seed(seed + 10_000)
        self.slots = torch.full((batch_size,), initial_state, dtype=torch.long)

    @property
    def rank(self) -> int:
        return self.trainer.global_rank if self.trainer is not None else 0

    def setup(self, stage: str) -> None:
        """Under DDP every process draws its own messages and channel noise (offset once, at
        ``fit``: a ``validate`` after training leaves the streams a checkpoint then saves as
        they are), and validates its own share of the validation messages: they must split
        evenly, as Lightning's sampler would otherwise repeat some to even the shares out
        (counted twice)."""
        world = self.trainer.world_size if self.trainer is not None else 1
        if self.val_messages % world:
            raise ConfigError(
                f"data.val_messages must be a multiple of the {world} DDP processes (each "
                f"validates its share once), got {self.val_messages}"
            )
        if self.rank and stage == "fit":
            self._offset_generators()

    def _offset_generators(self) -> None:
        gen = self.channel_generator
        base = int(torch.randint(0, 2**62, (1,), generator=gen))
        gen.manual_seed(base + self.rank)

    def messages(self, iteration: int) -> torch.Tensor:
        """Iteration ``iteration``'s messages (B, k), the same whenever they are drawn."""
        gen = torch.Generator().manual_seed(stream_seed(self.seed, self.rank, iteration))
        return torch.randint(0, 2, (self.batch_size, self.k), generator=gen)

    def sample_messages(self) -> torch.Tensor:
        """The next iteration's messages."""
        return self.messages(self.iterations_done)

    def send(self, encoder: Encoder, message: torch.Tensor) -> Transmission:
        """Messages (B, l, mu) in +-1 sent from the slots through the EAS channel with the
        channel's generator; the slots stay where they are until :meth:`advance`."""
        return transmit(encoder, self.channel, message, self.slots, self.channel_generator)

    def play(self, U: torch.Tensor) -> torch.Tensor:
        """Codewords U (K B, S, n), K of them for each slot in turn (slot b plays rows b,
        B + b, ...), played from the slots: the states (K B, n + 1)."""
        starts = self.slots.repeat(U.shape[0] // len(self.slots))
        return self.channel.rollout(starts, U, self.channel_generator)[0]

    def randn(self, *shape: int, device: torch.device | str = "cpu") -> torch.Tensor:
        """Standard normal noise from the channel's generator (the critic's neighbours, drawn
        in the same stream as the channel noise, so a resumed run draws them again), drawn on
        the CPU and handed over on ``device``."""
        noise = torch.randn(*shape, generator=self.channel_generator, device="cpu")
        return noise.to(device)

    def advance(self, end_states: torch.Tensor) -> None:
        """After an iteration: count it, and move the slots on (continuous mode) or keep
        them (reset)."""
        self.iterations_done += 1
        if self.mode == "continuous":
            self.slots = end_states.to("cpu", copy=True)

    def start_validation(self, encoder: Encoder, burn_in_messages: int) -> None:
        """Validation slots start in s_0 with a generator of their own (the same at every
        validation; under DDP each rank's own) and, like the evaluator's, first send
        ``burn_in_messages`` messages each that are not counted, so the validation reward is
        the long-run one."""
        self.val_generator = torch.Generator().manual_seed(self._validation_seed())
        slots = torch.full(
            (self.val_batch_size,), self.initial_state, dtype=torch.long, device="cpu"
        )

        def send(bits, slots, gen):
            return transmit(encoder, self.channel, message_blocks(bits, encoder.spec), slots, gen)

        self.val_slots = burn_in(send, slots, self.k, burn_in_messages, self.val_generator)

    def _validation_seed(self) -> int:
        """seed + 1 for a single process and DDP's rank 0; every other rank its own, so the
        ranks' validation noise is independent."""
        if not self.rank:
            return self.seed + 1
        return stream_seed(self.seed + 1, self.rank)

    def validation_send(self, encoder: Encoder, message: torch.Tensor) -> Transmission:
        """A validation batch (N <= val_batch_size messages) sent from the first N
        validation slots, which then move on to where the messages ended."""
        N = message.shape[0]
        sent = transmit(encoder, self.channel, message, self.val_slots[:N], self.val_generator)
        self.val_slots[:N] = sent.states[:, -1].cpu()
        return sent

    def train_dataloader(self) -> DataLoader:
        return DataLoader(_RandomMessages(self), batch_size=None)

    def val_dataloader(self) -> DataLoader:
        gen = torch.Generator().manual_seed(self.seed + 20_000)  # the same set every time
        bits = torch.randint(0, 2, (self.val_messages, self.k), generator=gen)
        return DataLoader(bits, batch_size=self.val_batch_size)

    def state_dict(self) -> dict:
        """Rank 0's slots and channel generator, and under DDP every rank's (gathered: all
        ranks build a checkpoint, rank 0 writes it), so each rank resumes its own."""
        state = {
            "slots": self.slots.clone(),
            "iterations_done": self.iterations_done,
            "channel_generator": self.channel_generator.get_state(),
        }
        if self.trainer is not None and self.trainer.world_size > 1:
            strategy = self.trainer.strategy  # NCCL gathers on the GPU, gloo on the CPU

            def gather(t):
                return strategy.all_gather(t.to(strategy.root_device)).cpu()

            state["rank_slots"] = gather(self.slots)  # (ranks, B)
            state["rank_channel_generators"] = gather(state["channel_generator"])
        return state

    def load_state_dict(self, state: dict) -> None:
        """A checkpoint from before the counted stream (no ``iterations_done``) keeps the
        count given to the constructor (the module's iteration). A rank the checkpoint has
        no streams of (one from before they were gathered, or from fewer ranks) moves off
        rank 0's."""
        self.iterations_done = int(state.get("iterations_done", self.iterations_done))
        if self.rank < len(state.get("rank_slots", [])):
            self.slots = state["rank_slots"][self.rank].clone()
            self.channel_generator.set_state(state["rank_channel_generators"][self.rank].clone())
            return
        self.slots = state["slots"].clone()
        self.channel_generator.set_state(state["channel_generator"])
        if self.rank:
            self._offset_generators()
