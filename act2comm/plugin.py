"""The plug-in API (the paper's "plug-in component" use): a transmitter that picks one
action per observed state to carry a message, and a receiver that decodes it from the
states alone, both step by step, for use inside any environment loop.

    tx, rx = Transmitter.from_checkpoint(path), Receiver.from_checkpoint(path)
    tx.start(bits, state); rx.start(state)
    for _ in range(tx.n):
        state = env.step(tx.act(state))  # your environment's step
        rx.observe(state)
    decoded = rx.decode()
"""

from __future__ import annotations

import torch

from act2comm.coder.quantizer import quantize
from act2comm.coder.system import labels_to_bits, message_blocks
from act2comm.errors import Act2CommError
from act2comm.evaluation.evaluate import load_checkpoint
from act2comm.training.module import Act2CommModule


class Transmitter:
    """Act2Comm's encoder, round by round: at the start of round tau it encodes z^(tau) from
    the message blocks and the feedback of the rounds before, then plays U[s_t, t]."""

    def __init__(self, module: Act2CommModule):
        self.module, self.spec = module, module.spec
        self.n = self.spec.n

    @classmethod
    def from_checkpoint(cls, path) -> Transmitter:
        return cls(load_checkpoint(path)[0])

    def start(self, bits, state: int) -> None:
        bits = torch.as_tensor(bits, dtype=torch.long).reshape(1, -1)
        if bits.shape[1] != self.spec.k or not ((bits == 0) | (bits == 1)).all():
            raise Act2CommError(f"a message is {self.spec.k} bits of 0 or 1")
        self.message = message_blocks(bits, self.spec)
        enc = self.module.encoder
        self.feedback = torch.zeros(1, self.spec.rounds, enc.feedback_width)
        self.states, self.actions, self.t = [int(state)], [], 0

    @torch.no_grad()
    def act(self, state: int) -> int:
        """The action for the state just observed (the first call gets the start state)."""
        if self.t >= self.n:
            raise Act2CommError("the message is sent; call start() for the next one")
        if self.t > 0:
            self.states.append(int(state))
        steps = self.spec.steps_per_round
        tau, i = divmod(self.t, steps)
        if i == 0:  # a new round: its feedback row holds the round before
            enc = self.module.encoder
            if tau > 0 and enc.feedback:
                s = torch.tensor([self.states[-steps - 1 :]])
                x = torch.tensor([self.actions[-steps:]])
                self.feedback[:, tau] = enc.feedback_rows(s, x)
            z = enc.beliefs(self.message[:, : tau + 1], self.feedback[:, : tau + 1], [tau])
            self.U = quantize(z[0, 0], self.module.mdp.n_actions)  # (S, steps)
        x = int(self.U[int(state), i])
        self.actions.append(x)
        self.t += 1
        return x


class Receiver:
    """Collects s_0 ... s_n, one state at a time, and decodes them with the neural decoder."""

    def __init__(self, module: Act2CommModule):
        self.module, self.spec = module, module.spec

    @classmethod
    def from_checkpoint(cls, path) -> Receiver:
        return cls(load_checkpoint(path)[0])

    def start(self, state: int) -> None:
        self.states = [int(state)]

    def observe(self, state: int) -> None:
        if len(self.states) > self.spec.n:
            raise Act2CommError("all n states of this message are in; call decode()")
        self.states.append(int(state))

    @torch.no_grad()
    def decode(self) -> list[int]:
        if len(self.states) != self.spec.n + 1:
            raise Act2CommError(f"decode needs s_0 ... s_n, {self.spec.n + 1} states")
        logits = self.module.decoder(torch.tensor([self.states]))
        return labels_to_bits(logits.argmax(-1), self.spec)[0].tolist()
