"""Chained round codes (coder/chained.py): round tau keyed by block tau - 1 too."""

import pytest
import torch

from act2comm.coder.bound import bit_fractions
from act2comm.coder.chained import (
    StartTracker,
    chain_start,
    chain_value,
    chain_value_and_gains,
    chained_code,
)
from act2comm.coder.spec import CodeSpec
from act2comm.coder.support import Edges
from act2comm.coder.warm_start import code_value, codewords, searched_round_code
from act2comm.envs import make_env


def _case(S=10, X=3, mu=2, n=3, seed=0):
    mdp = make_env("random", n_states=S, n_actions=X, n_next=3, seed=seed)
    T = torch.tensor(mdp.T)
    gen = torch.Generator().manual_seed(seed)
    V = 2**mu
    code = torch.randint(0, X, (V, V, S, n), generator=gen)
    return mdp, T, Edges.of(T), torch.tensor(mdp.r), code


def _kernel(T, rule_v, rule_w):
    """sqrt(T(s, u_v(s), s') T(s, u_w(s), s')) for one step's rules (S,): (S, S)."""
    S = T.shape[0]
    return (T[torch.arange(S), rule_v] * T[torch.arange(S), rule_w]).sqrt()


def _dense_bound(code, T, w):
    """J of the chained code from dense (S, S) kernel products: every block with every previous
    and every next block (tail-biting)."""
    V, _, _, n = code.shape
    h = bit_fractions(V.bit_length() - 1).to(T.dtype)

    def across(x, row_v, row_w):  # x pushed through one round of the pair's kernels
        for t in range(n):
            x = x @ _kernel(T, row_v[:, t], row_w[:, t])
        return x

    J = 0.0
    for a in range(V):
        for b in range(V):
            for v in range(V):
                for u in range(V):
                    if u != v:
                        x = across(
                            across(w.clone(), code[a, v], code[a, u]), code[v, b], code[u, b]
                        )
                        J += h[v, u] * x.sum() / V
    return float(J) / V**2


def test_the_chained_bound_is_the_two_round_bhattacharyya_sum_of_every_block():
    mdp, T, G, r, code = _case()
    w = chain_start(code, G, 0)
    J = chain_value_and_gains(code, G, r, w)[0]
    assert J == pytest.approx(_dense_bound(code, T, w), rel=1e-10)


def test_a_round_code_copied_for_every_previous_block_keeps_its_bound_and_reward():
    mdp, T, G, r, code = _case()
    round_code = code[0]
    copies = round_code[None].expand(4, -1, -1, -1).clone()
    assert chain_value(copies, G, r, 0) == pytest.approx(code_value(round_code, G, r, 0))


def test_the_chained_gains_are_the_changes_of_bound_and_reward():
    """First order in the bound: a row plays in both rounds of one pair (a = x, b = y for row
    (x, y)); exact in the reward, linear in the rules at a fixed start distribution."""
    mdp, T, G, r, code = _case()
    w = chain_start(code, G, 0)
    J, reward, dJ, dR = chain_value_and_gains(code, G, r, w)
    gen = torch.Generator().manual_seed(1)
    for _ in range(40):
        where = tuple(int(torch.randint(0, m, (1,), generator=gen)) for m in code.shape)
        x = (int(code[where]) + 1) % T.shape[1]
        moved = code.clone()
        moved[where] = x
        J2, reward2, _, _ = chain_value_and_gains(moved, G, r, w)
        assert dJ[where + (x,)] == pytest.approx(J2 - J, rel=0.3, abs=1e-12)
        assert dR[where + (x,)] == pytest.approx(reward2 - reward, abs=1e-12)  # linear in w


def test_the_start_tracker_follows_the_exact_start_distribution_after_a_flip():
    mdp, T, G, r, code = _case(S=24)
    track = StartTracker(G, 0)
    assert torch.equal(track(code), chain_start(code, G, 0))  # exact at the first code
    code[1, 2, 3, 0] = (code[1, 2, 3, 0] + 1) % 3
    assert torch.allclose(track(code), chain_start(code, G, 0), atol=1e-10)


def _searched_point(flips):
    """A random 12-state MDP, uniform pi, a level 0.05 below the all-zero code's reward, and
    the round code searched there: (G, r, pi, level, round code (4, 12, 4))."""
    mdp = make_env("random", n_states=12, n_actions=3, n_next=3, seed=2)
    T, r = torch.tensor(mdp.T), torch.tensor(mdp.r)
    G, spec = Edges.of(T), CodeSpec.create(8, 2, "1/2")
    pi = torch.full((12, 3), 1 / 3, dtype=torch.float64)
    level = float(code_value(torch.zeros(4, 12, 4, dtype=torch.long), G, r, 0)[1]) - 0.05
    round_code = searched_round_code(spec, pi, G, r, level, 4, flips, 1, 0, seed=0)[0, 0]
    return G, r, pi, level, round_code


def test_the_chained_search_meets_its_level_below_the_round_codes_bound():
    G, r, pi, level, round_code = _searched_point(200)
    J0, reward0 = code_value(round_code, G, r, 0)
    chained = chained_code(round_code, pi, G, r, level, 4, 200, 0, seed=0)
    J, reward = chain_value(chained, G, r, 0)
    assert reward >= level and J < J0


def test_a_chained_codes_codewords_key_each_round_by_the_block_before_the_first_by_the_last():
    spec = CodeSpec.create(6, 2, "1/2")  # 3 rounds of 4 steps
    gen = torch.Generator().manual_seed(0)
    code = torch.randint(0, 3, (4, 4, 5, 4), generator=gen)  # (V_prev, V, S, n)
    full = code[None, None].expand(spec.rounds, 5, -1, -1, -1, -1)
    bits = torch.tensor([[1, 0, 0, 1, 1, 1]])  # blocks 2, 1, 3
    U = codewords(bits, torch.zeros(1, 3, dtype=torch.long), full, spec)[0]
    assert torch.equal(U[:, 0:4], code[3, 2])
    assert torch.equal(U[:, 4:8], code[2, 1])
    assert torch.equal(U[:, 8:12], code[1, 3])


@pytest.mark.parametrize(
    "init", [{"chain": True, "search": 0}, {"chain": True, "search": 10, "by_start": True}]
)
def test_a_chained_code_needs_the_search_and_no_code_per_start_state(init):
    from act2comm.config import ConfigError, validate

    net = {"start_feedback": True}
    with pytest.raises(ConfigError, match="model.init.chain=true needs"):
        validate({"model": {"init": {"code": "random_code", **init}, "net": net}})


def test_the_search_aims_above_the_level_but_short_of_the_optimum():
    from act2comm.coder.target import aimed_level
    from act2comm.config import REWARD_SLACK
    from act2comm.theory import solve_optimum

    mdp = make_env("catch_ball", p=0.2)
    assert aimed_level(mdp, 0.8) == pytest.approx(0.8 + REWARD_SLACK / 2)
    top = solve_optimum(mdp).value
    near = top - 0.01  # V + REWARD_SLACK / 2 would be above V*
    assert aimed_level(mdp, near) == pytest.approx(near + 0.0025)


def test_the_chain_decoder_gives_every_blocks_exact_posterior():
    import itertools

    from act2comm.coder.decoder import chain_posteriors

    gen = torch.Generator().manual_seed(0)
    L = torch.randn(2, 3, 4, 4, generator=gen, dtype=torch.float64)  # (N, l, V_a, V_v)
    got = torch.log_softmax(chain_posteriors(L), -1)
    want = torch.full((2, 3, 4), -torch.inf, dtype=torch.float64)
    for seq in itertools.product(range(4), repeat=3):
        prev = seq[-1:] + seq[:-1]  # tail-biting
        score = sum(L[:, tau, prev[tau], seq[tau]] for tau in range(3))
        for tau, v in enumerate(seq):
            want[:, tau, v] = torch.logaddexp(want[:, tau, v], score)
    torch.testing.assert_close(got, torch.log_softmax(want, -1))


def test_the_chain_decoder_trains_without_a_transformer():
    from act2comm.coder.build import networks, problem_from_config
    from act2comm.config import validate

    config = validate(
        {
            "code": {"k": 6, "mu": 3, "rate": "1/2"},
            "model": {"net": {"decoder_input": "chain_pairs"}},
        }
    )
    problem = problem_from_config({"name": "lucky_wheel"}, config.code)
    _, decoder, _ = networks(problem, config.model.net)
    assert decoder.transformer is None and decoder.embed.embedding_dim == 64  # (a, v) scores
    logits = decoder(torch.randint(0, 3, (5, 13)))
    assert logits.shape == (5, 2, 8)
    logits.sum().backward()
    assert decoder.embed.weight.grad.abs().sum() > 0


def _chain_networks(**net):
    from act2comm.coder.build import networks, problem_from_config
    from act2comm.config import validate

    net = {"feedback": False, "previous_block": True, "d": 64, **net}
    config = validate(
        {
            "code": {"k": 6, "mu": 2, "rate": "1/2"},
            "model": {
                "net": net,
                "init": {"chain": True, "search": 20},
                "tail": {"encoder_iterations": 0},
            },
        }
    )
    problem = problem_from_config({"name": "lucky_wheel"}, config.code)
    return problem, networks(problem, config.model.net)


def test_a_previous_block_encoder_sees_the_last_block_at_round_one_and_only_whole_messages():
    torch.manual_seed(0)
    problem, (encoder, _, _) = _chain_networks()
    message = 2.0 * torch.randint(0, 2, (5, 3, 2)).float() - 1.0
    other = message.clone()
    other[:, 2] = -other[:, 2]  # another last block
    z, z_other = (encoder.beliefs(m, None, [0, 1, 2]) for m in (message, other))
    assert not torch.allclose(z[:, 0], z_other[:, 0])  # round 1 follows the last block
    with pytest.raises(ValueError, match="whole messages"):
        encoder.beliefs(message[:, :2], None, [1])


def test_the_encoder_fitted_to_a_chained_code_plays_it():
    from act2comm.coder.warm_start import fit_to_code

    torch.manual_seed(0)
    problem, (encoder, _, _) = _chain_networks()
    mdp, spec = problem.mdp, problem.spec
    gen = torch.Generator().manual_seed(0)
    code = torch.randint(
        0, mdp.n_actions, (4, 4, mdp.n_states, spec.steps_per_round), generator=gen
    )
    full = code[None, None].expand(spec.rounds, mdp.n_states, -1, -1, -1, -1)
    opt = torch.optim.Adam(encoder.parameters())
    agreement = fit_to_code(encoder, problem.channel, full, 300, 64, 0, opt, 1e-2)
    assert agreement > 0.99


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"model": {"init": {"chain": True, "search": 5}}}, "go together"),
        ({"model": {"net": {"previous_block": True}}}, "feedback=false"),
        (
            {
                "model": {
                    "net": {"previous_block": True, "feedback": False},
                    "init": {"chain": True, "search": 5},
                }
            },
            "encoder_iterations=0",
        ),
        (
            {
                "code": {"k": 3, "mu": 3},
                "model": {
                    "net": {"previous_block": True, "feedback": False},
                    "init": {"chain": True, "search": 5},
                    "tail": {"encoder_iterations": 0},
                },
            },
            "code.k / code.mu >= 2",
        ),
        (
            {
                "code": {"k": 6, "mu": 3},
                "model": {
                    "net": {"previous_block": True, "feedback": False, "chain_memory": 2},
                    "init": {"chain": True, "search": 5},
                    "tail": {"encoder_iterations": 0},
                },
            },
            "code.k / code.mu >= 3",
        ),
    ],
)
def test_a_chained_code_refuses_what_cannot_play_it(overrides, message):
    from act2comm.config import ConfigError, TrainConfig, validate

    with pytest.raises(ConfigError, match=message):
        validate({"env": {"name": "lucky_wheel"}, **overrides}, TrainConfig)


@pytest.mark.parametrize("memory", [1, 2])
def test_a_chain_decoder_scored_from_the_code_gives_its_exact_block_posteriors(memory):
    from act2comm.coder.system import block_labels
    from act2comm.schemes.map_decoder import all_messages

    problem, (_, decoder, _) = _chain_networks(decoder_input="chain_pairs", chain_memory=memory)
    mdp, spec = problem.mdp, problem.spec
    gen = torch.Generator().manual_seed(0)
    shape = (4,) * (memory + 1) + (mdp.n_states, spec.steps_per_round)
    code = torch.randint(0, mdp.n_actions, shape, generator=gen)
    T = torch.tensor(mdp.T)
    decoder.score_code(code, T)
    bits = all_messages(spec.k)
    full = code[None, None].expand(spec.rounds, mdp.n_states, *code.shape)
    book = codewords(bits, torch.zeros(64, spec.rounds, dtype=torch.long), full, spec)
    s0 = torch.zeros(8, dtype=torch.long)
    states, _ = problem.channel.rollout(s0, book[torch.arange(8) * 7], gen)
    steps = torch.arange(states.shape[1] - 1)
    ll = torch.stack(  # log P(states | message m) for all 64 messages: (8, 64)
        [
            T[states[:, :-1], book[m][states[:, :-1], steps], states[:, 1:]].log().sum(1)
            for m in range(64)
        ],
        1,
    )
    labels = block_labels(bits, spec)  # (64, l)
    want = torch.stack(
        [
            torch.stack([torch.logsumexp(ll[:, labels[:, tau] == v], 1) for v in range(4)], 1)
            for tau in range(spec.rounds)
        ],
        1,
    )
    got = decoder(states).double()
    torch.testing.assert_close(got.softmax(-1), want.softmax(-1), atol=1e-6, rtol=0)


def test_the_bound_of_a_code_keyed_by_two_blocks_before_is_its_three_round_sum():
    """Every block with the two before it and the two after it, over the three rounds it keys."""
    import itertools

    mdp, T, G, r, _ = _case(S=8, n=2)
    gen = torch.Generator().manual_seed(3)
    V, n = 4, 2
    code = torch.randint(0, 3, (V, V, V, 8, n), generator=gen)
    w = chain_start(code, G, 0)
    h = bit_fractions(2).to(T.dtype)
    J = 0.0
    for v, u in itertools.permutations(range(V), 2):
        for a1, a2, b1, b2 in itertools.product(range(V), repeat=4):
            x = w.clone()
            for keys in ((a1, a2, None), (a2, None, b1), (None, b1, b2)):
                row_v = code[tuple(v if k is None else k for k in keys)]
                row_u = code[tuple(u if k is None else k for k in keys)]
                for t in range(n):
                    x = x @ _kernel(T, row_v[:, t], row_u[:, t])
            J += float(h[v, u] * x.sum()) / V**4
    assert chain_value(code, G, r, 0)[0] == pytest.approx(J / V, rel=1e-10)


def test_a_search_keyed_by_two_blocks_before_starts_from_the_one_below_and_meets_its_level():
    G, r, pi, level, round_code = _searched_point(100)
    one = chained_code(round_code, pi, G, r, level, 4, 100, 0, seed=0)
    two = chained_code(one, pi, G, r, level, 4, 100, 0, seed=0)
    assert two.shape == (4, 4, 4, 12, 4)
    copies = one[None].expand(4, -1, -1, -1, -1)
    assert chain_value(copies, G, r, 0) == pytest.approx(chain_value(one, G, r, 0))
    J, reward = chain_value(two, G, r, 0)
    assert reward >= level and J <= chain_value(one, G, r, 0)[0]


def test_codewords_and_posteriors_keyed_by_two_blocks_before_count_round_the_cycle():
    import itertools

    from act2comm.coder.decoder import chain_posteriors

    spec = CodeSpec.create(6, 2, "1/2")  # 3 rounds of 4 steps
    gen = torch.Generator().manual_seed(0)
    code = torch.randint(0, 3, (4, 4, 4, 5, 4), generator=gen)  # (v_-2, v_-1, v, S, n)
    full = code[None, None].expand(spec.rounds, 5, *code.shape)
    bits = torch.tensor([[1, 0, 0, 1, 1, 1]])  # blocks 2, 1, 3
    U = codewords(bits, torch.zeros(1, 3, dtype=torch.long), full, spec)[0]
    assert torch.equal(U[:, 0:4], code[1, 3, 2])
    assert torch.equal(U[:, 4:8], code[3, 2, 1])
    assert torch.equal(U[:, 8:12], code[2, 1, 3])
    L = torch.randn(2, 4, 4, 2, generator=gen, dtype=torch.float64)  # V = 2, l = 4: (N, l, V^2, V)
    L.requires_grad_()
    got = torch.log_softmax(chain_posteriors(L), -1)
    got[:, :, 0].sum().backward()  # trainable: no NaN from the cycle's impossible starts
    assert torch.isfinite(L.grad).all() and L.grad.abs().sum() > 0
    got, L = got.detach(), L.detach()
    want = torch.full((2, 4, 2), -torch.inf, dtype=torch.float64)
    for seq in itertools.product(range(2), repeat=4):
        score = sum(L[:, t, 2 * seq[t - 2] + seq[t - 1], seq[t]] for t in range(4))
        for t, v in enumerate(seq):
            want[:, t, v] = torch.logaddexp(want[:, t, v], score)
    torch.testing.assert_close(got, torch.log_softmax(want, -1))


def test_an_encoder_keyed_by_two_blocks_before_sees_the_second_last_at_round_one():
    torch.manual_seed(0)
    problem, (encoder, _, _) = _chain_networks(chain_memory=2)
    message = 2.0 * torch.randint(0, 2, (5, 3, 2)).float() - 1.0
    other = message.clone()
    other[:, 1] = -other[:, 1]  # another block 2: two before round 1, round the cycle
    z, z_other = (encoder.beliefs(m, None, [0]) for m in (message, other))
    assert not torch.allclose(z, z_other)
