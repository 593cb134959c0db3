"""The evaluation loop with fake sources and schemes, and the accumulators against hand counts."""

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from act2comm.errors import ConfigError
from act2comm.evaluation import loop
from act2comm.evaluation.accumulators import BitErrors, PlayedFrequencies, Reward


class FakeSource:
    """Batches of ``slots`` all-zero messages of k bits; message i of every batch is decoded
    with bit errors on its first ``wrong[i]`` bits. Counts its warm-up batches."""

    def __init__(self, slots, k, wrong):
        self.slots, self.k, self.wrong = slots, k, wrong
        self.warmed, self.sent = 0, 0

    def warm_up(self):
        assert self.sent == 0, "burn-in comes before every counted batch"
        self.warmed += 1

    def __call__(self):
        bits = torch.zeros(self.slots, self.k, dtype=torch.long)
        decoded = bits.clone()
        for i, w in enumerate(self.wrong):
            decoded[i, :w] = 1
        self.sent += 1
        return loop.Batch(bits, {"fake": decoded, "perfect": bits.clone()})


class Seen:
    """An accumulator that keeps what it was given."""

    def __init__(self):
        self.batches = []

    def update(self, batch):
        self.batches.append(batch)

    def compute(self):
        return len(self.batches)


def test_plan_rounds_up_to_whole_batches_and_caps_the_slots():
    assert loop.plan(1000, 300, None, None) == loop.Plan(300, 4)
    assert loop.plan(50, 300, None, None) == loop.Plan(50, 1)
    assert loop.plan(50, 300, 10, 900) == loop.Plan(300, 3)  # target_errors: max_messages
    with pytest.raises(ConfigError, match="n_messages"):
        loop.plan(0, 10, None, None)


def test_the_loop_counts_every_batch_after_the_burn_in():
    source, seen = FakeSource(4, 5, [2, 0, 1, 0]), Seen()
    errors = BitErrors("fake", 5, seed=0)
    ran = loop.run(source, [seen, errors], slots=4, rounds=3, burn_in=2)
    assert source.warmed == 2 and source.sent == 3 and seen.compute() == 3
    assert (ran.rounds, ran.messages, ran.errors) == (3, 12, 9)
    r = errors.compute()
    assert r["ber"] == 9 / 60 and r["bler"] == 6 / 12  # burn-in batches are not counted


def test_the_loop_stops_at_target_errors_of_the_headline_rule():
    source = FakeSource(4, 5, [2, 0, 1, 0])  # 3 bit errors, 2 message errors per batch
    ran = loop.run(source, [], slots=4, rounds=100, target_errors=10)
    assert ran.rounds == 4 and ran.errors == 12  # stops in the batch that reaches 10
    blocks = loop.run(
        FakeSource(4, 5, [2, 0, 1, 0]),
        [],
        slots=4,
        rounds=100,
        target_errors=5,
        target_unit="block",
    )
    assert blocks.rounds == 3 and blocks.errors == 6
    capped = loop.run(FakeSource(4, 5, [0, 0, 0, 0]), [], slots=4, rounds=7, target_errors=1)
    assert capped.rounds == 7 and capped.errors == 0  # no error: the message limit
    with pytest.raises(ConfigError, match="target_unit"):
        loop.run(FakeSource(4, 5, []), [], slots=4, rounds=1, target_unit="message")


class Liar:
    """A real random code whose only decoder returns the sent bits with the first bit of
    the first ``wrong`` messages of every batch flipped."""

    decoders = ("liar",)

    def __init__(self, wrong):
        from act2comm.coder.spec import CodeSpec
        from act2comm.envs import make_env
        from act2comm.schemes.random_code import RandomCode

        mdp = make_env("lucky_wheel")
        self.code = RandomCode(mdp, CodeSpec.create(6, 3, "1/2"), np.full((3, 2), 0.5), 0)
        self.spec, self.mdp, self.channel = self.code.spec, mdp, self.code.channel
        self.target, self.wrong, self.transmits = self.code.target, wrong, 0

    def transmit(self, bits, slots, gen):
        self.bits, self.transmits = bits, self.transmits + 1
        return self.code.transmit(bits, slots, gen)

    def decode(self, states, rules):
        decoded = self.bits.clone()
        decoded[: self.wrong, 0] ^= 1
        return {"liar": decoded}


def test_evaluate_counts_a_scheme_s_known_errors():
    from act2comm.evaluation.evaluate import evaluate

    liar = Liar(wrong=3)
    report = evaluate(liar, 100, 40, seed=0, decoders=("liar",), burn_in=2)
    assert liar.transmits == 2 + 3  # 2 burn-in batches, 3 counted (100 rounded up to 120)
    assert (report["n_messages"], report["slots"], report["messages_per_slot"]) == (120, 40, 3)
    assert report["burn_in_messages"] == 2 and report["decoder"] == "liar"
    assert report["ber"] == 9 / (120 * 6) and report["bler"] == 9 / 120
    stopped = evaluate(Liar(3), 10**6, 40, seed=0, decoders=("liar",), target_errors=10)
    assert stopped["n_messages"] == 4 * 40 and stopped["target_unit"] == "bit"


def test_accumulators_against_a_hand_count():
    sent = SimpleNamespace(
        states=torch.tensor([[0, 1, 1], [2, 0, 1]]), actions=torch.tensor([[1, 0], [1, 1]])
    )  # steps (state, action): (0,1) (1,0) (2,1) (0,1)
    target = np.array([[0.5, 0.5], [1.0, 0.0], [0.0, 1.0]])
    batch = loop.Batch(torch.zeros(2, 1, dtype=torch.long), {}, sent)
    played = PlayedFrequencies(target)
    played.update(batch)
    # state 0: 2 visits, both action 1 -> (0, 1); state 1: (1, 0); state 2: (0, 1)
    by_hand = 2 / 4 * np.mean(np.square([0 - 0.5, 1 - 0.5])) + 0 + 0
    assert played.compute() == pytest.approx(by_hand)
    r = torch.tensor([[0.0, 1.0], [2.0, 3.0], [4.0, 5.0]])
    reward = Reward(lambda s, a: r[s[:, :-1], a], slots=2)
    reward.update(batch)
    reward.update(batch)
    # slot 0: r(0,1) = 1, r(1,0) = 2 -> 1.5; slot 1: r(2,1) = 5, r(0,1) = 1 -> 3
    assert reward.compute()["reward"] == pytest.approx(2.25)
