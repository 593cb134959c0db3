"""The Monte-Carlo loop, after sionna's ``sim_ber``: batches from a source until a message
count or an error count, each batch handed to accumulators.

The loop knows messages, bits and decoded bits only. A source sends one batch of messages
and decodes it (:class:`Source`: a scheme with its slots, or a fake one in a test); the
accumulators (:mod:`act2comm.evaluation.accumulators`) count what they are made for from
each :class:`Batch`; the loop counts the headline rule's errors to stop, and times it.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from typing import Any, Protocol

import torch
from tqdm import tqdm

from act2comm.errors import ConfigError

UNITS = ("bit", "block")  # what ``target_errors`` counts


@dataclass(frozen=True)
class Batch:
    """One batch of counted messages: ``bits`` (B, k) sent, ``decoded`` {rule: (B, k)} with
    the headline rule first, and ``sent``, whatever else the source produced (a scheme's
    Transmission), for the accumulators that read it."""

    bits: torch.Tensor
    decoded: dict[str, torch.Tensor]
    sent: Any = None


class Source(Protocol):
    def warm_up(self) -> None:
        """Send one batch that is not counted (burn-in)."""

    def __call__(self) -> Batch:
        """Send and decode one counted batch."""


class Accumulator(Protocol):
    def update(self, batch: Batch) -> None: ...

    def compute(self) -> Any: ...


@dataclass(frozen=True)
class Plan:
    """``slots`` messages per batch and at most ``rounds`` batches."""

    slots: int
    rounds: int


def plan(
    n_messages: int, batch_size: int, target_errors: int | None, max_messages: int | None
) -> Plan:
    """``n_messages`` rounded up to whole batches of min(batch_size, messages); with
    ``target_errors`` the limit is ``max_messages`` (default ``n_messages``)."""
    if n_messages <= 0 or batch_size <= 0:
        raise ConfigError("n_messages and batch_size must be > 0")
    limit = n_messages if target_errors is None else (max_messages or n_messages)
    slots = min(batch_size, limit)
    return Plan(slots, math.ceil(limit / slots))


@dataclass(frozen=True)
class LoopResult:
    rounds: int  # counted batches
    messages: int  # counted messages
    errors: int  # the headline rule's errors, in the unit of target_errors
    seconds: float  # the counted batches' wall time (burn-in excluded)


def run(
    source: Source,
    accumulators: list[Accumulator],
    *,
    slots: int,
    rounds: int,
    burn_in: int = 0,
    target_errors: int | None = None,
    target_unit: str = "bit",
    progress: bool | None = None,
) -> LoopResult:
    """``burn_in`` uncounted batches, then counted ones, each given to every accumulator,
    until ``rounds`` batches or, with ``target_errors``, that many bit errors (``target_unit
    ="block"``: message errors) of the headline rule. ``progress``: a bar with messages/s,
    the BER so far and the ETA (None: when stderr is a terminal)."""
    if target_unit not in UNITS:
        raise ConfigError(f"target_unit must be bit or block, got {target_unit!r}")
    for _ in range(burn_in):
        source.warm_up()
    quiet = not (sys.stderr.isatty() if progress is None else progress)
    bar = tqdm(total=rounds * slots, unit="msg", disable=quiet)
    t0, done, messages, bits, errors, bit_errors = time.perf_counter(), 0, 0, 0, 0, 0
    while done < rounds and (target_errors is None or errors < target_errors):
        batch = source()
        wrong = (next(iter(batch.decoded.values())) != batch.bits).sum(1)
        errors += int(wrong.sum() if target_unit == "bit" else (wrong > 0).sum())
        bit_errors += int(wrong.sum())
        for accumulator in accumulators:
            accumulator.update(batch)
        done, messages, bits = done + 1, messages + len(batch.bits), bits + batch.bits.numel()
        bar.update(len(batch.bits))
        del batch  # its rules (B, S, n) go before the next batch's are made
        bar.set_postfix(ber=f"{bit_errors / max(1, bits):.3g}")
    bar.close()
    return LoopResult(done, messages, errors, time.perf_counter() - t0)
