"""What the evaluation loop counts, one torchmetrics ``Metric`` each: ``update(batch)`` with
a :class:`~act2comm.evaluation.loop.Batch`, ``compute()`` its part of the report.

torchmetrics gives the update/compute/reset protocol and states that would reduce over
ranks; the states are kept exactly as the numbers need them (per-message error counts for
the bootstrap, per-slot reward sums for the slots' interval, float32 frequency sums), so a
report does not depend on how the batches were pooled.
"""

from __future__ import annotations

import numpy as np
import torch
from torchmetrics import Metric
from torchmetrics.utilities import dim_zero_cat

from act2comm.coder.quantizer import hard_frequencies, played_mse
from act2comm.evaluation.stats import ber_interval, clopper_pearson, mean_interval


def _per_message(states: list[torch.Tensor] | torch.Tensor) -> np.ndarray:
    return dim_zero_cat(states).numpy()


class BitErrors(Metric):
    """One decoding rule's bit errors per message: BER and BLER with their 95% intervals
    (messages as the units, :mod:`act2comm.evaluation.stats`)."""

    full_state_update = False

    def __init__(self, rule: str, k: int, seed: int):
        super().__init__()
        self.rule, self.k, self.seed = rule, k, seed
        self.add_state("errors", default=[], dist_reduce_fx="cat")

    def update(self, batch) -> None:
        self.errors.append((batch.decoded[self.rule] != batch.bits).sum(1))

    def compute(self) -> dict:
        errors = _per_message(self.errors)
        N, block_errors = len(errors), int((errors > 0).sum())
        return {
            "ber": float(errors.sum() / (N * self.k)),
            "ber_ci95": list(ber_interval(errors, self.k, seed=self.seed)),
            "bler": block_errors / N,
            "bler_ci95": list(clopper_pearson(block_errors, N)),
        }


class MapGain(Metric):
    """How much exact MAP (or its beam search) beats the neural decoder on the same messages:
    per-message paired differences (neural - MAP) of block errors (vs ``ml``, ``beam``) and
    of bit errors / k (vs ``ml_bitwise``, ``beam_bitwise``), with t-intervals over messages;
    empty without ``neural`` or MAP."""

    full_state_update = False
    PAIRS = (
        ("ml", "bler_neural_minus_ml", lambda e, k: (e > 0).astype(float)),
        ("ml_bitwise", "ber_neural_minus_ml_bitwise", lambda e, k: e / k),
        ("beam", "bler_neural_minus_beam", lambda e, k: (e > 0).astype(float)),
        ("beam_bitwise", "ber_neural_minus_beam_bitwise", lambda e, k: e / k),
    )

    def __init__(self, k: int, rules):
        super().__init__()
        self.k = k
        self.rules = [r for r in ("neural", *(pair[0] for pair in self.PAIRS)) if r in rules]
        for rule in self.rules:
            self.add_state(rule, default=[], dist_reduce_fx="cat")

    def update(self, batch) -> None:
        for rule in self.rules:
            getattr(self, rule).append((batch.decoded[rule] != batch.bits).sum(1))

    def compute(self) -> dict:
        errors = {rule: _per_message(getattr(self, rule)) for rule in self.rules}
        gain = {}
        for rule, name, diff in self.PAIRS:
            if rule in errors and "neural" in errors:
                d = diff(errors["neural"], self.k) - diff(errors[rule], self.k)
                gain[name] = float(d.mean())
                gain[name + "_ci95"] = list(mean_interval(d))
        return gain


class Reward(Metric):
    """The reward per step, averaged over each slot's steps; the slots are independent
    chains, so the interval is a t-interval over their averages. ``rewards(states,
    actions)`` is the channel's reward of each step."""

    full_state_update = False

    def __init__(self, rewards, slots: int):
        super().__init__()
        self.rewards = rewards
        self.add_state("slot_reward", default=torch.zeros(slots), dist_reduce_fx="cat")
        self.add_state("rounds", default=torch.tensor(0), dist_reduce_fx="max")

    def update(self, batch) -> None:
        self.slot_reward += self.rewards(batch.sent.states, batch.sent.actions).mean(1)
        self.rounds += 1

    def compute(self) -> dict:
        per_slot = (self.slot_reward / int(self.rounds)).numpy()
        return {"reward": float(per_slot.mean()), "reward_ci95": list(mean_interval(per_slot))}


class CodewordFrequencies(Metric):
    """The mean over messages of each codeword's action frequencies f_U(x|s); ``compute``:
    their mean squared error against the target policy ``target`` (S, X)."""

    full_state_update = False

    def __init__(self, target: np.ndarray):
        super().__init__()
        self.target = target
        self.add_state("freq", default=torch.zeros(target.shape), dist_reduce_fx="sum")
        self.add_state("messages", default=torch.tensor(0), dist_reduce_fx="sum")

    def update(self, batch) -> None:
        self.freq += hard_frequencies(batch.sent.U, self.target.shape[1]).sum(0)
        self.messages += len(batch.bits)

    def compute(self) -> float:
        f_U = (self.freq / int(self.messages)).numpy()
        return float(((f_U - self.target) ** 2).mean())


class PlayedFrequencies(Metric):
    """The frequencies of the actions actually played, state by state; ``compute``: their
    visit-weighted mean squared error against ``target`` (S, X)."""

    full_state_update = False

    def __init__(self, target: np.ndarray):
        super().__init__()
        self.target = target
        self.add_state("played", default=torch.zeros(target.shape), dist_reduce_fx="sum")
        self.add_state("visits", default=torch.zeros(target.shape[0]), dist_reduce_fx="sum")

    def update(self, batch) -> None:
        n_states, n_actions = self.target.shape
        pairs = batch.sent.states[:, :-1] * n_actions + batch.sent.actions  # (s_t, x_t) as one
        sums = torch.bincount(pairs.flatten(), minlength=n_states * n_actions)
        sums = sums.view(n_states, n_actions)
        self.played += sums
        self.visits += sums.sum(1)

    def compute(self) -> float:
        pi = torch.as_tensor(self.target).float()
        return float(played_mse(self.played, self.visits, pi))
