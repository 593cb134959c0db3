"""The plug-in API (the paper's "plug-in component" use): a transmitter that picks one
action per observed state to carry a message, and a receiver that decodes it from the
states alone, both step by step, for use inside any environment loop.

    tx, rx = Transmitter.from_checkpoint(path), Receiver.from_checkpoint(path)
    tx.start(bits, state); rx.start(state)
    for _ in range(tx.n):
        state = env.step(tx.act(state))  # your environment's step
        rx.observe(state)
    decoded = rx.decode()

Both wrap a *scheme* (see ``act2comm.evaluation.evaluate.evaluate``): a trained checkpoint
(``NeuralScheme``) or a baseline such as ``act2comm.schemes.random_code.RandomCode``.
"""

from __future__ import annotations

import torch

from act2comm.errors import Act2CommError
from act2comm.schemes.neural import load_coder


class Transmitter:
    """At the start of each coding round it asks the scheme for the round's decision rules
    (Act2Comm: z^(tau) from the message blocks and the feedback of the rounds before), then
    plays x_t = U[s_t, t]."""

    def __init__(self, scheme):
        self.scheme, self.spec = scheme, scheme.spec
        self.n = self.spec.n

    @classmethod
    def from_checkpoint(cls, path) -> Transmitter:
        return cls(load_coder(path)[0])

    def start(self, bits, state: int) -> None:
        bits = torch.as_tensor(bits, dtype=torch.long).reshape(-1)
        if bits.shape[0] != self.spec.k or not ((bits == 0) | (bits == 1)).all():
            raise Act2CommError(f"a message is {self.spec.k} bits of 0 or 1")
        self.bits, self.states, self.actions = bits, [int(state)], []

    def act(self, state: int) -> int:
        """The action for the state just observed (the first call gets the start state)."""
        t = len(self.actions)
        if t >= self.n:
            raise Act2CommError("the message is sent; call start() for the next one")
        if t > 0:
            self.states.append(int(state))
        steps = self.spec.steps_per_round
        if t % steps == 0:  # a new coding round
            self.U = self.scheme.round_rules(self.bits, self.states, self.actions)
        x = int(self.U[int(state), t % steps])
        self.actions.append(x)
        return x


class Receiver:
    """Collects s_0 ... s_n, one state at a time, and decodes them with one of the scheme's
    decoders (a checkpoint: ``neural``, ``ml`` or ``ml_bitwise``)."""

    def __init__(self, scheme, decoder: str | None = None):
        decoder = decoder or scheme.decoders[0]
        if decoder not in scheme.decoders:
            raise Act2CommError(f"decoder must be one of {scheme.decoders}, got {decoder!r}")
        self.scheme, self.spec, self.decoder = scheme, scheme.spec, decoder

    @classmethod
    def from_checkpoint(cls, path, decoder: str = "neural") -> Receiver:
        return cls(load_coder(path)[0], decoder)

    def start(self, state: int) -> None:
        self.states = [int(state)]

    def observe(self, state: int) -> None:
        if len(self.states) > self.spec.n:
            raise Act2CommError("all n states of this message are in; call decode()")
        self.states.append(int(state))

    def decode(self) -> list[int]:
        if len(self.states) != self.spec.n + 1:
            raise Act2CommError(f"decode needs s_0 ... s_n, {self.spec.n + 1} states")
        states = torch.tensor([self.states])
        return self.scheme.decode(states, (self.decoder,))[self.decoder][0].tolist()
