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


def _dense_bound(code, T, w, rounds):
    """J of the chained code from dense (S, S) kernel products, block by block."""
    V, _, _, n = code.shape
    h = bit_fractions(V.bit_length() - 1).to(T.dtype)

    def across(x, row_v, row_w):  # x pushed through one round of the pair's kernels
        for t in range(n):
            x = x @ _kernel(T, row_v[:, t], row_w[:, t])
        return x

    total = 0.0
    for block in range(rounds):
        prevs = [0] if block == 0 else range(V)
        nexts = [None] if block == rounds - 1 else range(V)
        J = 0.0
        for a in prevs:
            for b in nexts:
                for v in range(V):
                    for u in range(V):
                        if u == v:
                            continue
                        x = across(w.clone(), code[a, v], code[a, u])
                        if b is not None:
                            x = across(x, code[v, b], code[u, b])
                        J += h[v, u] * x.sum() / V
        total += J / (len(prevs) * len(nexts))
    return float(total) / rounds


@pytest.mark.parametrize("rounds", [1, 2, 4])
def test_the_chained_bound_is_the_two_round_bhattacharyya_sum_of_every_block(rounds):
    mdp, T, G, r, code = _case()
    w = chain_start(code, G, 0)
    J = chain_value_and_gains(code, G, r, w, rounds)[0]
    assert J == pytest.approx(_dense_bound(code, T, w, rounds), rel=1e-10)


def test_a_round_code_copied_for_every_previous_block_keeps_its_bound_and_reward():
    mdp, T, G, r, code = _case()
    round_code = code[0]
    copies = round_code[None].expand(4, -1, -1, -1).clone()
    assert chain_value(copies, G, r, 0, 4) == pytest.approx(code_value(round_code, G, r, 0))


@pytest.mark.parametrize("rounds", [1, 4])
def test_the_chained_gains_are_the_changes_of_bound_and_reward(rounds):
    """Exact for one round; with two a row plays in both rounds of one pair (a = x, b = y for
    row (x, y)), where the gain is first order."""
    mdp, T, G, r, code = _case()
    w = chain_start(code, G, 0)
    J, reward, dJ, dR = chain_value_and_gains(code, G, r, w, rounds)
    gen = torch.Generator().manual_seed(1)
    for _ in range(40):
        where = tuple(int(torch.randint(0, m, (1,), generator=gen)) for m in code.shape)
        x = (int(code[where]) + 1) % T.shape[1]
        moved = code.clone()
        moved[where] = x
        J2, reward2, _, _ = chain_value_and_gains(moved, G, r, w, rounds)
        rel = 1e-9 if rounds == 1 else 0.3
        assert dJ[where + (x,)] == pytest.approx(J2 - J, rel=rel, abs=1e-12)
        assert dR[where + (x,)] == pytest.approx(reward2 - reward, abs=1e-12)  # linear in w


def test_the_start_tracker_follows_the_exact_start_distribution_after_a_flip():
    mdp, T, G, r, code = _case(S=24)
    track = StartTracker(G, 0)
    assert torch.equal(track(code), chain_start(code, G, 0))  # exact at the first code
    code[1, 2, 3, 0] = (code[1, 2, 3, 0] + 1) % 3
    assert torch.allclose(track(code), chain_start(code, G, 0), atol=1e-10)


def test_the_chained_search_meets_its_level_below_the_round_codes_bound():
    mdp = make_env("random", n_states=12, n_actions=3, n_next=3, seed=2)
    T, r = torch.tensor(mdp.T), torch.tensor(mdp.r)
    G, spec = Edges.of(T), CodeSpec.create(8, 2, "1/2")
    pi = torch.full((12, 3), 1 / 3, dtype=torch.float64)
    level = float(code_value(torch.zeros(4, 12, 4, dtype=torch.long), G, r, 0)[1]) - 0.05
    round_code = searched_round_code(spec, pi, G, r, level, 4, 200, 1, 0, seed=0)[0, 0]
    J0, reward0 = code_value(round_code, G, r, 0)
    chained = chained_code(round_code, pi, G, r, level, 4, 200, 0, spec.rounds, seed=0)
    J, reward = chain_value(chained, G, r, 0, spec.rounds)
    assert reward >= level and J < J0


def test_a_chained_codes_codewords_key_each_round_by_the_block_before():
    spec = CodeSpec.create(6, 2, "1/2")  # 3 rounds of 4 steps
    gen = torch.Generator().manual_seed(0)
    code = torch.randint(0, 3, (4, 4, 5, 4), generator=gen)  # (V_prev, V, S, n)
    full = code[None, None].expand(spec.rounds, 5, -1, -1, -1, -1)
    bits = torch.tensor([[1, 0, 0, 1, 1, 1]])  # blocks 2, 1, 3
    U = codewords(bits, torch.zeros(1, 3, dtype=torch.long), full, spec)[0]
    assert torch.equal(U[:, 0:4], code[0, 2])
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
        prev = (0,) + seq[:-1]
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
