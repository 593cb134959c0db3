"""Start the encoder at a linear block code (``model.encoder_init=simplex``; ours, not in
the paper).

The critic and the union-bound search both move a hard-quantized code by local steps, and on
the wheel they settle in local optima of its sign pattern (README, "Why the critic's wheel
code stalls"). This instead fits the encoder, before training, to play in every round and
every state row the codeword of the binary linear (mu / R, mu) code of
:func:`act2comm.theory.erasure_codes.simplex_generator` (the nonzero mu-bit columns, cycled),
which is the exhaustive optimum on the wheel's BEC(0.2) rounds at mu / R = 6 and 9. The fit
is a cross-entropy on the encoder's own rollouts (so it sees the feedback it will see), with
its own Adam and generator; training then goes on from the fitted encoder.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from act2comm.channel import EASChannel
from act2comm.coder.encoder import Encoder, belief_map
from act2comm.coder.quantizer import quantize
from act2comm.coder.spec import CodeSpec
from act2comm.coder.system import message_blocks, transmit
from act2comm.theory.erasure_codes import simplex_generator


def simplex_codewords(bits: torch.Tensor, spec: CodeSpec) -> torch.Tensor:
    """The code's binary actions for messages (N, k): block tau's codeword in round tau's
    steps, (N, n)."""
    G = torch.as_tensor(simplex_generator(spec.mu, spec.steps_per_round), dtype=torch.long)
    return (bits.reshape(-1, spec.rounds, spec.mu).long() @ G % 2).reshape(bits.shape[0], -1)


def fit_to_simplex_code(
    encoder: Encoder, channel: EASChannel, steps: int, batch: int, lr: float, seed: int
) -> float:
    """Fit ``encoder`` to the simplex code in every state row; returns the fraction of a
    fresh batch's codeword entries (all states) that quantize to the code's action."""
    spec, gen = encoder.spec, torch.Generator().manual_seed(seed)
    opt = torch.optim.Adam(encoder.parameters(), lr=lr)
    rounds = list(range(spec.rounds))

    def batch_of_targets():
        bits = torch.randint(0, 2, (batch, spec.k), generator=gen)
        s0 = torch.randint(0, channel.n_states, (batch,), generator=gen)
        message = message_blocks(bits, spec)
        feedback = transmit(encoder, channel, message, s0, gen).feedback  # its own rollouts
        target = simplex_codewords(bits, spec)[:, None].expand(-1, channel.n_states, -1)
        return message, feedback, target.float()

    for _ in range(steps):
        message, feedback, target = batch_of_targets()
        Z = belief_map(encoder.beliefs(message, feedback, rounds))  # (N, S, n)
        loss = F.binary_cross_entropy_with_logits(Z, target)  # Z > 0 plays action 1
        opt.zero_grad()
        loss.backward()
        opt.step()
    message, feedback, target = batch_of_targets()
    with torch.no_grad():
        U = quantize(belief_map(encoder.beliefs(message, feedback, rounds)), 2)
    return float((U == target).float().mean())
