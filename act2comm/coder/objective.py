"""The search loss of training (``model.loss.encoder=bound|search``, ours): the union bound J
of coder/bound.py on each scored round of a batch's messages, with greedy flips of the hard
code and, for ``search``, a cross-entropy that moves the flipped entries; on T's support where
it is sparse (coder/support.py)."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from act2comm.coder.bound import bit_fractions, round_codebooks
from act2comm.coder.encoder import Encoder
from act2comm.coder.quantizer import quantize, soft_actions
from act2comm.coder.support import flip_gains, reward_gains, search_form, straight_through_bound


def greedy_flips(
    U: torch.Tensor,
    T: torch.Tensor,
    s0: torch.Tensor,
    h: torch.Tensor,
    flips: int,
    r: torch.Tensor | None = None,
    reward_weight: float = 0.0,
):
    """Up to ``flips`` greedy steps on each codebook of U (N, V, S, n): the single entry change
    that lowers J - reward_weight * (the round's mean reward per step) most, while one does
    (ours: with reward_weight = lambda > 0 the search trades bits against the reward the code
    earns where it is played). Returns the new codebooks and each one's drop of that score (N,)."""
    U, drop = U.clone(), torch.zeros(U.shape[0], dtype=T.dtype, device=T.device)
    rows = torch.arange(U.shape[0], device=U.device)
    for _ in range(flips):
        gains = flip_gains(U, T, s0, h)[1]
        if reward_weight > 0:
            gains = gains - reward_weight * reward_gains(U, T, r, s0)[1]
        best, where = gains.flatten(1).min(dim=1)
        better = best < -1e-12
        if not better.any():
            break
        drop = drop - torch.where(better, best, 0.0)
        entry, x = where // T.shape[1], where % T.shape[1]
        flat = U.flatten(1)
        flat[rows[better], entry[better]] = x[better]
        U = flat.reshape(U.shape)
    return U, drop


def encoder_objective(
    encoder: Encoder,
    T: torch.Tensor,
    message: torch.Tensor,
    feedback: torch.Tensor | None,
    states: torch.Tensor,
    mode: str,
    gamma: float,
    flips: int,
    flip_weight: float = 1.0,
    r: torch.Tensor | None = None,
    reward_weight: float = 0.0,
    messages: int | None = None,
    anchor: float = 0.0,
    rounds: list[int] | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """(loss, J of the hard code), both means over messages and rounds (``rounds``: those
    rounds only; None: every round).

    ``bound``: the loss is J, its gradient that of the soft actions (straight-through at the
    pair kernels). ``search`` adds, for the entries the greedy flips change, the cross-entropy
    of sigmoid(z) to the centre (x + 1/2) / |X| of the new action's quantizer bin, weighted by
    ``flip_weight`` times the drop of J the flips promise: the gradient pushes exactly them
    across their thresholds; ``reward_weight`` > 0 (lambda) lets the flips trade J against
    the round's reward (:func:`greedy_flips`). ``messages``: only the first this many of the
    batch are scored (the cost is linear in them). ``anchor`` > 0 (ours, for a warm-started
    encoder) adds that weight times the cross-entropy of every entry to the flipped code,
    action x taught as x / (|X| - 1), and drops the soft gradient of J: the encoder then
    moves by the flips alone (the soft gradient drifts a fitted code: docs/tradeoff.md)."""
    spec, X, T = encoder.spec, T.shape[1], search_form(T)
    if messages is not None:
        message, states = message[:messages], states[:messages]
        feedback = None if feedback is None else feedback[:messages]
    h = bit_fractions(spec.mu).to(T.device, T.dtype)
    loss, J = 0.0, 0.0
    rounds = list(range(spec.rounds)) if rounds is None else rounds
    for tau in rounds:
        z = round_codebooks(encoder, message, feedback, tau)  # (N, V, S, steps)
        s0 = states[:, tau * spec.steps_per_round]
        U = quantize(z.detach(), X)
        soft = soft_actions(z, X, gamma) if anchor == 0 else None  # the soft gradient
        round_J = straight_through_bound(U, soft, T, s0, h).mean()
        loss, J = loss + round_J, J + round_J.detach()
        if mode == "search":
            better, drop = greedy_flips(U, T, s0, h, flips, r, reward_weight)
            target = (better.to(z.dtype) + 0.5) / X
            ce = F.binary_cross_entropy_with_logits(z, target, reduction="none")
            flip = (ce * (better != U)).flatten(1).sum(1)  # over the changed entries
            loss = loss + flip_weight * (drop.to(z.dtype) * flip).mean()
            if anchor > 0:
                kept = better.to(z.dtype) / (X - 1)
                loss = loss + anchor * F.binary_cross_entropy_with_logits(z, kept)
    return loss / len(rounds), J / len(rounds)
