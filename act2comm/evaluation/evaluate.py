"""Evaluate any scheme at a point (:func:`evaluate`); a checkpoint's and a baseline's runs
are built in :mod:`~act2comm.evaluation.runs`.

Messages are sent back to back (continuous operation) from up to ``batch_size`` independent
slots, each starting in the MDP's initial state and counted only after a burn-in, or each
message from the initial state (``mode=reset``). The report carries BER and BLER with 95%
intervals (messages as the units), the reward with its interval, C(V) at the reward reached,
the message count, how they were sampled (slots, messages per slot, burn-in) and the
provenance of the numbers. The loop is :mod:`~act2comm.evaluation.loop`, what it counts
:mod:`~act2comm.evaluation.accumulators`, the report :mod:`~act2comm.evaluation.report`.
"""

from __future__ import annotations

import torch

from act2comm.config import MODES
from act2comm.errors import ConfigError
from act2comm.evaluation import loop
from act2comm.evaluation.accumulators import (
    BitErrors,
    CodewordFrequencies,
    MapGain,
    PlayedFrequencies,
    Reward,
)
from act2comm.evaluation.report import measurements
from act2comm.schemes import Scheme
from act2comm.schemes.map_decoder import BEAM_DECODERS, MAP_DECODERS


class SchemeSource:
    """A scheme as the loop's source: each batch sends ``slots`` messages of k random bits
    (drawn from ``gen``) and decodes them with every rule in ``decoders``. Continuous
    operation: each slot starts where its last message ended; ``mode="reset"``: in s_0."""

    def __init__(
        self, scheme: Scheme, decoders, slots: int, mode: str, gen: torch.Generator, bits_gen=None
    ):
        self.scheme, self.decoders, self.mode, self.gen = scheme, tuple(decoders), mode, gen
        self.bits_gen = gen if bits_gen is None else bits_gen  # the messages' own, where given
        self.initial = torch.full((slots,), scheme.mdp.initial_state, dtype=torch.long)
        self.slots = self.initial

    def _bits(self) -> torch.Tensor:
        shape = (self.initial.shape[0], self.scheme.spec.k)
        return torch.randint(0, 2, shape, generator=self.bits_gen, device="cpu")

    def warm_up(self) -> None:
        sent = self.scheme.transmit(self._bits(), self.slots, self.gen)
        self.slots = sent.states[:, -1].cpu()

    def __call__(self) -> loop.Batch:
        bits = self._bits()
        start = self.slots if self.mode == "continuous" else self.initial
        sent = self.scheme.transmit(bits, start, self.gen)
        decoded = self.scheme.decode(sent.states, self.decoders)
        self.slots = sent.states[:, -1]
        return loop.Batch(bits, {rule: decoded[rule] for rule in self.decoders}, sent)


@torch.no_grad()
def evaluate(
    scheme: Scheme,
    n_messages: int,
    batch_size: int,
    seed: int,
    mode: str = "continuous",
    decoders=("neural",),
    burn_in: int | None = None,
    target_errors: int | None = None,
    max_messages: int | None = None,
    target_unit: str = "bit",
    progress: bool | None = None,
    message_seed: int | None = None,
) -> dict:
    """Send messages with a scheme and decode each batch with every rule in ``decoders``
    (the first one heads the report).

    Continuous operation: ``slots`` = min(batch_size, messages) independent slots start in
    s_0; each first sends ``burn_in`` messages that are not counted (default
    :meth:`TabularMDP.burn_in_messages`), then its counted messages back to back, so reward,
    BER and C(V) are those of the long-run regime whatever the message count.
    ``mode="reset"`` starts every message in s_0 (no burn-in). ``n_messages`` is rounded up
    to whole batches; with ``target_errors`` messages go until that many bit errors (or
    message errors, ``target_unit="block"``) of the first decoder or ``max_messages``
    (sionna's ``sim_ber`` rule). ``progress``: a bar (None: when stderr is a terminal).
    ``message_seed``: the message bits from a generator of their own, so that schemes with
    the same burn-in send the same messages (``act2comm compare``); by default they come
    from ``seed``'s generator, which the channel draws from too.

    A scheme has ``spec``, ``mdp``, ``channel``, ``target`` (pi), ``decoders`` (the rules it
    offers), ``transmit(bits, slots, gen) -> Transmission`` and ``decode(states, rules) ->
    {rule: bits}``.
    """
    batches = loop.plan(n_messages, batch_size, target_errors, max_messages)
    if mode not in MODES:
        raise ConfigError(f"mode must be one of {MODES}, got {mode!r}")
    unknown = [d for d in decoders if d not in scheme.decoders]
    if unknown:
        raise ConfigError(f"decoder must be one of {scheme.decoders}, got {unknown[0]!r}")
    spec, mdp = scheme.spec, scheme.mdp
    if mode == "reset":
        burn_in = 0
    elif burn_in is None:
        burn_in = mdp.burn_in_messages(scheme.target, spec.n)
    errors = [BitErrors(rule, spec.k, seed) for rule in decoders]
    gain = MapGain(spec.k, decoders)
    reward = Reward(scheme.channel.rewards, batches.slots)
    codewords, played = CodewordFrequencies(scheme.target), PlayedFrequencies(scheme.target)
    gen = torch.Generator().manual_seed(seed)
    bits_gen = None if message_seed is None else torch.Generator().manual_seed(message_seed)
    source = SchemeSource(scheme, decoders, batches.slots, mode, gen, bits_gen)
    ran = loop.run(
        source,
        [*errors, gain, reward, codewords, played],
        slots=batches.slots,
        rounds=batches.rounds,
        burn_in=burn_in,
        target_errors=target_errors,
        target_unit=target_unit,
        progress=progress,
    )
    return measurements(
        decoders={e.rule: e.compute() for e in errors},
        map_gain=gain.compute(),
        reward=reward.compute(),
        policy_mse=codewords.compute(),
        played_mse=played.compute(),
        mdp=mdp,
        k=spec.k,
        n=spec.n,
        rate=float(spec.rate),
        n_messages=ran.messages,
        slots=batches.slots,
        messages_per_slot=ran.rounds,
        burn_in=burn_in,
        target_errors=target_errors,
        target_unit=target_unit,
        seconds=ran.seconds,
        mode=mode,
    )


def decoders_for(decoder: str, offered) -> tuple[str, ...]:
    """The rules run on the same messages: the requested one first; asking for an exact MAP
    (or beam) rule also runs the other rule of its pair and the neural decoder where the
    scheme offers them (the posterior is shared, the neural decoder is cheap), so the report
    compares them."""
    for pair in (MAP_DECODERS, BEAM_DECODERS):
        if decoder in pair:
            others = [d for d in (*pair, "neural") if d != decoder and d in offered]
            return (decoder, *others)
    return (decoder,)
