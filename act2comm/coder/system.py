"""One pass through the Act2Comm pipeline (Sec. 5 (1), Algorithm 1 lines 2-16): message ->
belief map Z -> codeword U -> EAS channel -> states, round by round when the encoder uses
feedback."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from act2comm.bits import bit_weights
from act2comm.channel import EASChannel
from act2comm.coder.encoder import Encoder, belief_map
from act2comm.coder.quantizer import quantize
from act2comm.coder.spec import CodeSpec


def message_blocks(bits: torch.Tensor, spec: CodeSpec) -> torch.Tensor:
    """m = [b_1; ...; b_l]: bits (N, k) -> the +-1 rows 2 b_tau - 1, (N, l, mu) (Sec. 5 (2a))."""
    return 2.0 * bits.reshape(-1, spec.rounds, spec.mu).float() - 1.0


def block_labels(bits: torch.Tensor, spec: CodeSpec) -> torch.Tensor:
    """Each block's value in 0 .. 2^mu - 1 (most significant bit first): (N, l)."""
    return (bits.reshape(-1, spec.rounds, spec.mu) * bit_weights(spec.mu, bits.device)).sum(-1)


def labels_to_bits(labels: torch.Tensor, spec: CodeSpec) -> torch.Tensor:
    """Inverse of :func:`block_labels`: (N, l) -> bits (N, k)."""
    return ((labels[..., None] // bit_weights(spec.mu, labels.device)) % 2).reshape(
        labels.shape[0], -1
    )


@dataclass
class Transmission:
    Z: torch.Tensor  # (N, S, n) belief map
    U: torch.Tensor  # (N, S, n) codeword: decision rules
    states: torch.Tensor  # (N, n + 1) s_0 ... s_n
    actions: torch.Tensor  # (N, n) x_t = U[s_t, t]
    feedback: torch.Tensor | None  # (N, l, F) encoder feedback rows, row tau from round tau-1

    def to(self, device: torch.device | str) -> Transmission:
        """The same transmission with its tensors on ``device``."""
        moved = {k: None if v is None else v.to(device) for k, v in vars(self).items()}
        return Transmission(**moved)


@torch.no_grad()
def transmit(
    encoder: Encoder,
    channel: EASChannel,
    message: torch.Tensor,
    s0: torch.Tensor,
    gen: torch.Generator,
) -> Transmission:
    """Send messages (N, l, mu) in +-1 from states s0 (N,) through the EAS channel: the
    encoder runs on its device, the channel on the CPU; the Transmission is on the encoder's
    device."""
    spec = encoder.spec
    message, s0 = message.to(encoder.device), s0.to(encoder.device)
    rounds = list(range(spec.rounds))
    if not encoder.feedback:  # Markov code: Z needs no channel output
        Z = belief_map(encoder.beliefs(message, None, rounds))
        U = quantize(Z, channel.n_actions)
        states, actions = channel.rollout(s0, U, gen)
        return Transmission(Z, U, states, actions, None)
    feedback = torch.zeros(
        message.shape[0], spec.rounds, encoder.feedback_width, device=message.device
    )
    feedback[:, 0] = encoder.first_feedback(s0)  # C^(1)
    zs, state_parts, action_parts = [], [s0[:, None]], []
    s, cache = s0, encoder.round_by_round(message.shape[0])
    for tau in rounds:
        z = encoder.round_belief(message, feedback, tau, cache)  # z^(tau)
        st, ac = channel.rollout(s, quantize(z, channel.n_actions), gen)
        if tau + 1 < spec.rounds:
            feedback[:, tau + 1] = encoder.feedback_rows(st, ac)  # C_tau
        zs.append(z)
        state_parts.append(st[:, 1:])
        action_parts.append(ac)
        s = st[:, -1]
    Z = torch.cat(zs, dim=2)
    return Transmission(
        Z,
        quantize(Z, channel.n_actions),
        torch.cat(state_parts, 1),
        torch.cat(action_parts, 1),
        feedback,
    )


def burn_in(send, slots: torch.Tensor, k: int, count: int, gen: torch.Generator) -> torch.Tensor:
    """Where ``slots`` stand after each sends ``count`` messages of k random bits that are not
    counted; ``send(bits, slots, gen)`` returns a Transmission (the evaluator's and the
    validation's warm-up to the long-run regime)."""
    for _ in range(count):
        bits = torch.randint(0, 2, (slots.shape[0], k), generator=gen, device="cpu")
        slots = send(bits, slots, gen).states[:, -1].cpu()
    return slots
