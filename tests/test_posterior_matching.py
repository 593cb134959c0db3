"""Reward-constrained posterior matching: exact Bayes, pi-matched actions, error-free decoding
well below capacity."""

import numpy as np
import pytest
import torch

from act2comm.coder.spec import CodeSpec
from act2comm.envs import make_env, random_mdp
from act2comm.errors import Act2CommError
from act2comm.evaluation.evaluate import evaluate
from act2comm.mdp import TabularMDP
from act2comm.schemes import intervals
from act2comm.schemes.posterior_matching import PosteriorMatching
from act2comm.theory import capacity


def _send(scheme, batch, seed=0):
    gen = torch.Generator().manual_seed(seed)
    bits = torch.randint(0, 2, (batch, scheme.spec.k), generator=gen)
    slots = torch.full((batch,), scheme.mdp.initial_state, dtype=torch.long)
    return bits, scheme.transmit(bits, slots, gen)


@pytest.mark.parametrize(
    "order, form", [("posterior", "table"), ("index", "table"), ("index", "intervals")]
)
def test_the_posterior_is_exact_bayes(order, form):
    """Brute force on k = 6: every message's likelihood is the product of T along the
    states, each action being that message's group at that step given the shared uniforms;
    the receiver's recomputation from the states alone agrees with the transmitter's copy.
    (By posterior, Catch the Ball's posteriors of different histories tie up to a rounding,
    which each form breaks its own way: there the interval form is checked against the table
    form on an MDP without such ties, below.)"""
    mdp = make_env("catch_ball", p=0.2)
    spec = CodeSpec.create(6, 3, "1/2")
    pm = PosteriorMatching(mdp, spec, capacity(mdp, 0.8).policy, seed=1, order=order, form=form)
    bits, sent = _send(pm, 8)
    states, u, kept = pm._last
    post = kept if form == "table" else kept.table(spec.k)
    assert torch.allclose(post.sum(1), torch.ones(8, dtype=torch.float64))
    assert torch.equal(pm.posterior(states, u), post)  # the receiver, from the states alone
    for b in range(3):
        # replay Bayes message by message, laying messages out as the scheme does
        p = np.full(2**spec.k, 1 / 2**spec.k)
        for t in range(spec.n):
            s, s2 = int(states[b, t]), int(states[b, t + 1])
            key = np.lexsort((np.arange(p.size), -p)) if order == "posterior" else np.arange(p.size)
            before = np.concatenate([[0.0], np.cumsum(p[key])[:-1]])
            theta = np.empty_like(p)
            theta[key] = before + float(u[b, t]) * p[key]
            cuts = np.cumsum(pm.target[s])[:-1]
            x = np.searchsorted(cuts, theta, side="right")
            p = p * mdp.T[s, x, s2]
            p = p / p.sum()
        assert np.allclose(p, post[b].numpy(), atol=1e-12)


@pytest.mark.compiled
def test_actions_follow_pi_and_the_reward_is_v():
    """With pi = pi*_V the played actions match pi(.|s) state by state within sampling error,
    and the reward approaches V (few slots, many messages: little start-up transient)."""
    mdp = make_env("erratic_robot")
    spec = CodeSpec.create(9, 3, "1/4")
    target = capacity(mdp, 0.45)
    pm = PosteriorMatching(mdp, spec, target.policy, seed=0)
    counts = np.zeros((mdp.n_states, mdp.n_actions))
    slots = torch.zeros(128, dtype=torch.long)
    gen = torch.Generator().manual_seed(0)
    for _ in range(20):
        bits = torch.randint(0, 2, (128, spec.k), generator=gen)
        sent = pm.transmit(bits, slots, gen)
        np.add.at(counts, (sent.states[:, :-1].numpy(), sent.actions.numpy()), 1)
        slots = sent.states[:, -1]
    visits = counts.sum(1)
    for s in np.flatnonzero(visits > 400):
        freq = counts[s] / visits[s]
        sigma = np.sqrt(target.policy[s] * (1 - target.policy[s]) / visits[s])
        assert np.all(np.abs(freq - target.policy[s]) <= 5 * sigma + 1e-9), s
    report = evaluate(pm, 2048, 64, seed=0, decoders=("ml",))
    assert abs(report["reward"] - 0.45) < 0.02


@pytest.mark.compiled
def test_noiseless_ball_well_below_capacity_decodes_without_error():
    mdp = make_env("catch_ball", p=0.0)
    spec = CodeSpec.create(12, 3, "1/5")
    pm = PosteriorMatching(mdp, spec, capacity(mdp, 1.5).policy, seed=0)
    report = evaluate(pm, 3072, 1024, seed=0, decoders=("ml", "ml_bitwise"))
    assert report["ber"] == 0 and report["n_messages"] == 3072
    assert abs(report["reward"] - 1.5) < 0.05


def test_posterior_matching_refuses_what_it_cannot_hold():
    mdp = make_env("lucky_wheel")
    pi = np.full((3, 2), 0.5)
    with pytest.raises(Act2CommError, match="k = 21 > 20; form=intervals runs at any k"):
        PosteriorMatching(mdp, CodeSpec.create(21, 3, "1/2"), pi, 0)
    pm = PosteriorMatching(mdp, CodeSpec.create(18, 3, "1/2"), pi, 0)
    with pytest.raises(Act2CommError, match=r"takes 2.3 GiB at .* use batch_size <= 861, or"):
        _send(pm, 1024)  # 1024 posteriors of 2^18 x 8 bytes, 108 bytes of rules each, and one
        # chunk of 48 messages x 2^18 x 27 bytes; 861 fit in 2 GiB
    with pytest.raises(Act2CommError, match="k = 963 > 960"):
        PosteriorMatching(mdp, CodeSpec.create(963, 3, "1/2"), pi, 0, form="intervals")
    pm = PosteriorMatching(mdp, CodeSpec.create(900, 3, "1/5"), pi, 0, form="intervals")
    with pytest.raises(Act2CommError, match="classes take 2.2 GiB at batch_size = 1024 .*<= 798$"):
        _send(pm, 1024)  # 4501 classes of 15 words (start, size) and a posterior, 1024 rows of
        # them and a chunk of scratch (33 words a class), the rules (3 x 4500 bytes) and
        # actions (4500 words)
    PosteriorMatching(mdp, CodeSpec.create(20, 4, "1/2"), pi, 0)  # the limits themselves pass
    PosteriorMatching(mdp, CodeSpec.create(960, 3, "1/2"), pi, 0, form="intervals")
    with pytest.raises(Act2CommError, match="form must be one of .*, got 'tree'"):
        PosteriorMatching(mdp, CodeSpec.create(6, 3, "1/2"), pi, 0, form="tree")
    with pytest.raises(Act2CommError, match="order must be one of"):
        PosteriorMatching(mdp, CodeSpec.create(6, 3, "1/2"), np.full((3, 2), 0.5), 0, "random")


def _generic(k: int, rate: str, seed: int = 3):
    """A chain that moves 1 or 2 states a step (more likely 2 the higher the action, by odds
    drawn for every state) and a random policy: no transition repeats within a message and no
    two factors T(s' | s, x) are equal, so the posteriors of different histories do not tie
    (on the paper's MDPs two histories that swap two factors tie exactly, and each form
    breaks such ties by its own rounding)."""
    spec, gen = CodeSpec.create(k, 3, rate), np.random.default_rng(seed)
    S = 2 * spec.n + 3
    T = np.zeros((S, 3, S))
    for s in range(S):
        for x, q in enumerate(np.sort(gen.uniform(0.1, 0.9, 3))):
            T[s, x, (s + 1) % S], T[s, x, (s + 2) % S] = 1 - q, q
    policy = gen.dirichlet(np.ones(3), size=S)
    return TabularMDP(T, np.zeros((S, 3)), name="chain"), spec, policy


def test_the_interval_form_sends_and_decodes_as_the_table_form():
    """Where no posteriors tie, the two forms lay the messages out alike: the same states,
    actions and decision rules, the same posterior, the same bits by bitwise MAP and, where
    one message is the most likely, by block MAP."""
    mdp, spec, policy = _generic(9, "1/3")
    runs = {}
    for form in ("table", "intervals"):
        pm = PosteriorMatching(mdp, spec, policy, seed=2, form=form)
        bits, sent = _send(pm, 64)
        runs[form] = sent, pm.posterior(sent.states, pm._last[1]), pm.decode(sent.states)
    (a, post_a, bits_a), (b, post_b, bits_b) = runs["table"], runs["intervals"]
    assert torch.equal(a.states, b.states) and torch.equal(a.actions, b.actions)
    assert torch.equal(a.U, b.U)
    assert torch.allclose(post_a, post_b, rtol=1e-9, atol=1e-15)
    assert torch.equal(bits_a["ml_bitwise"], bits_b["ml_bitwise"])
    single = (post_a == post_a.max(1, keepdim=True).values).sum(1) == 1
    assert single.sum() > 16 and torch.equal(bits_a["ml"][single], bits_b["ml"][single])
    assert (bits_b["ml_bitwise"] != bits).any()  # errors happen: the test is not trivial


def test_the_interval_form_sends_128_bits_through_the_wheel():
    """k = 128 (mu = 4) at R = 1/3, far below C = 0.8 bits/step: every bit arrives, and the
    posterior ends on the true message alone."""
    mdp = make_env("lucky_wheel")
    spec = CodeSpec.create(128, 4, "1/3")
    pm = PosteriorMatching(mdp, spec, capacity(mdp, None).policy, seed=0, form="intervals")
    bits, sent = _send(pm, 32)
    decoded = pm.decode(sent.states)
    assert torch.equal(decoded["ml"], bits) and torch.equal(decoded["ml_bitwise"], bits)
    start, size, _, count = pm._last[2]
    assert (count == 1).all() and (size[:, 0] == [1, 0, 0]).all()  # one message is left:
    assert np.array_equal(start[:, 0], intervals.from_bits(bits.numpy(), 3))  # the true one
    first = pm.classes(sent.states[:, :1].contiguous(), pm._last[1])  # before any step:
    assert (first.count == 1).all() and (first.size[:, 0] == [0, 0, 1]).all()  # all 2^128
    assert (first.start[:, 0] == 0).all() and (first.post[:, 0] == 2.0**-128).all()


def test_index_arithmetic_of_the_interval_form():
    """Indices of 130 bits as 64-bit words: bits round trip, a float's integer value is
    set exactly, and the count of indices below x with bit w set is that of Python's
    integers."""
    gen = np.random.default_rng(0)
    bits = gen.integers(0, 2, size=(16, 130))
    words = intervals.from_bits(bits, intervals.limbs_for(130))
    assert np.array_equal(intervals.to_bits(words, 130), bits)
    value = [int("".join(map(str, row)), 2) for row in bits]
    out = np.zeros(3, np.uint64)
    intervals._set_float(out, float(2**100 + 2**60))
    assert sum(int(w) << (64 * i) for i, w in enumerate(out)) == 2**100 + 2**60
    for x, row in zip(value, words, strict=True):
        for w in (0, 5, 63, 64, 100, 129):
            expected = (x >> (w + 1)) << w | (x & ((1 << w) - 1) if (x >> w) & 1 else 0)
            intervals._ones_below(row, w, out)
            assert sum(int(v) << (64 * i) for i, v in enumerate(out)) == expected


def test_the_interval_form_s_bit_marginals_are_the_table_s():
    """Each bit's two masses read off the classes equal the sums over the written-out
    posterior."""
    mdp, spec, policy = _generic(9, "1/3")
    pm = PosteriorMatching(mdp, spec, policy, seed=2, form="intervals")
    _send(pm, 16)
    classes = pm._last[2]
    sums = np.empty((16, 9, 2))
    intervals.bit_marginals(*classes, sums, np.empty((16, 4, 1), np.uint64))
    table = classes.table(9).numpy()
    for j in range(9):
        one = (np.arange(2**9) >> (8 - j)) & 1
        assert np.allclose(sums[:, j, 1], table[:, one == 1].sum(1), rtol=1e-12)
        assert np.allclose(sums[:, j, 0], table[:, one == 0].sum(1), rtol=1e-12)


def test_the_interval_receiver_breaks_ties_with_generators_of_its_own():
    """Block MAP among tied classes and bitwise MAP on tied marginals draw from the
    receiver's generators, seeded by the scheme: the decoded bits do not depend on torch's
    global generator. The interval form writes out as a (B, 2^k) table up to k = 20."""
    mdp = make_env("catch_ball", p=0.2)
    spec = CodeSpec.create(12, 3, "1/2")
    decoded = []
    for global_seed in (1, 2):
        pm = PosteriorMatching(mdp, spec, capacity(mdp, 0.8).policy, seed=4, form="intervals")
        _, sent = _send(pm, 256)
        torch.manual_seed(global_seed)
        decoded.append(pm.decode(sent.states))
    table = pm._last[2].table(12)
    tied = (table == table.max(1, keepdim=True).values).sum(1) > 1
    assert tied.sum() > 16  # ties at the top are common here: the rule is exercised
    for rule in ("ml", "ml_bitwise"):
        assert torch.equal(decoded[0][rule], decoded[1][rule])
    spec = CodeSpec.create(18, 3, "1/2")
    pm = PosteriorMatching(mdp, spec, capacity(mdp, 0.8).policy, seed=4, form="intervals")
    _send(pm, 2)
    post = pm._last[2].table(18)
    assert post.shape == (2, 2**18) and torch.allclose(
        post.sum(1), torch.ones(2, dtype=torch.float64)
    )


def test_decoding_in_chunks_changes_no_bit(monkeypatch):
    """The MAP decoders score a few messages at a time (SCORE_BYTES): with chunks of 3 and
    of 7 messages both rules give the bits of one pass, ties drawn alike (Catch the Ball's
    posteriors tie)."""
    from act2comm.schemes import map_decoder

    mdp = make_env("catch_ball", p=0.2)
    pm = PosteriorMatching(mdp, CodeSpec.create(6, 3, "1/2"), capacity(mdp, 0.8).policy, seed=1)
    _, sent = _send(pm, 20)
    decoded = []
    for rows in (20, 3, 7):
        monkeypatch.setattr(map_decoder, "SCORE_BYTES", rows * 2**6 * 8)
        pm.receiver = type(pm.receiver)(pm, seed=1)  # its tie generators afresh
        decoded.append(pm.decode(sent.states))
    for rule in decoded[0]:
        assert all(torch.equal(decoded[0][rule], d[rule]) for d in decoded[1:])


def test_a_batch_in_chunks_sends_the_same_messages(monkeypatch):
    """A batch too large for CHUNK_BYTES runs a few messages at a time. On an MDP without
    ties up to a rounding, chunks of 3 and of 5 give the states, actions and rules of one
    pass, posteriors equal to a rounding and the same decoded bits; the rules take a byte an
    action."""
    from act2comm.schemes import posterior_matching

    mdp = random_mdp(6, 3, seed=4)
    spec = CodeSpec.create(6, 3, "1/2")
    policy = capacity(mdp).policy
    out = []
    for rows in (None, 3, 5):
        if rows is not None:
            per = 2**spec.k * PosteriorMatching(mdp, spec, policy, seed=1)._candidate_bytes()
            monkeypatch.setattr(posterior_matching, "CHUNK_BYTES", rows * per)
        pm = PosteriorMatching(mdp, spec, policy, seed=1)
        assert min(pm._chunk_rows(), 20) == (rows or 20)
        _, sent = _send(pm, 20)
        out.append((sent, pm._last[2], pm.decode(sent.states)))
    (sent, post, decoded), chunked = out[0], out[1:]
    assert sent.U.dtype == torch.int8
    for other, other_post, other_decoded in chunked:
        for name in ("states", "actions", "U"):
            assert torch.equal(getattr(sent, name), getattr(other, name))
        assert torch.allclose(post, other_post, rtol=1e-12, atol=0)
        assert all(torch.equal(decoded[r], other_decoded[r]) for r in decoded)
