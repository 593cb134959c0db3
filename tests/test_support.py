"""The code search on T's support (coder/support.py) against the dense forms of coder/bound.py."""

import pytest
import torch

from act2comm.coder import bound, support
from act2comm.envs import make_env


def _sparse_case(seed=0):
    mdp = make_env("random", n_states=96, n_actions=3, n_next=2, seed=seed)
    T = torch.tensor(mdp.T)
    gen = torch.Generator().manual_seed(seed)
    U = torch.randint(0, 3, (2, 8, 96, 5), generator=gen)
    s0 = torch.softmax(torch.randn(2, 96, generator=gen, dtype=T.dtype), -1)
    return T, torch.tensor(mdp.r), U, s0


def test_sparse_mdps_get_the_edge_form_and_the_papers_keep_the_dense_one():
    T = _sparse_case()[0]
    assert isinstance(support.search_form(T), support.Edges)
    for name in ("lucky_wheel", "catch_ball", "erratic_robot"):
        dense = torch.tensor(make_env(name).T)
        assert support.search_form(dense) is dense
    many = torch.tensor(make_env("random", n_states=40, n_actions=2).T)
    assert isinstance(support.search_form(many), support.Full)


@pytest.mark.parametrize("form", [support.Edges, support.Full])
@pytest.mark.parametrize("start", ["distribution", "state"])
def test_edge_gains_equal_the_dense_gains(start, form):
    T, r, U, s0 = _sparse_case()
    if start == "state":
        s0 = torch.tensor([3, 17])
    G, h = form.of(T), bound.bit_fractions(3).to(T.dtype)
    for edge, dense in [
        (support.flip_gains(U, G, s0, h), bound.flip_gains(U, T, s0, h)),
        (support.reward_gains(U, G, r, s0), bound.reward_gains(U, T, r, s0)),
    ]:
        for a, b in zip(edge, dense, strict=True):
            torch.testing.assert_close(a, b, rtol=1e-9, atol=1e-12)
    torch.testing.assert_close(
        support.hard_bound(U, G, s0, h), bound.hard_bound(U, T, s0, h), rtol=1e-9, atol=1e-12
    )
    torch.testing.assert_close(
        support.mean_round_product(U, G), support.mean_round_product(U, T), rtol=1e-9, atol=1e-12
    )


@pytest.mark.parametrize("dense_rows", [0, 1 << 30])
def test_both_ways_of_the_round_product_equal_the_dense_chain(dense_rows, monkeypatch):
    """Edges.round_product as sparse matrix products and as rows pushed a step at a time."""
    T, _, U, _ = _sparse_case(1)
    monkeypatch.setattr(support, "DENSE_ROWS", dense_rows)
    torch.testing.assert_close(
        support.mean_round_product(U, support.Edges.of(T)),
        support.mean_round_product(U, T),
        rtol=1e-9,
        atol=1e-12,
    )


def test_every_flip_of_the_edge_search_is_one_the_dense_search_would_take():
    """The two forms break exact ties (structurally equal gains) by rounding, so their greedy
    paths may part at a tie; each edge-form flip must be a best flip in the dense form."""
    from act2comm.coder.warm_start import _value_and_gains, round_start

    T, r, U = _sparse_case(1)[:3]
    G, code = support.Edges.of(T), U[0]
    for _ in range(12):
        gains = [_value_and_gains(code, form, r, round_start(code, form, 0))[2] for form in (G, T)]
        where = int(gains[0].flatten().argmin())
        assert float(gains[1].flatten()[where]) <= float(gains[1].min()) + 1e-12
        flat = code.flatten().clone()
        flat[where // 3] = where % 3
        code = flat.reshape(code.shape)


@pytest.mark.parametrize("form", [support.Edges, support.Full])
def test_the_straight_through_bound_and_its_gradient_equal_the_dense_ones(form):
    T, _, U, s0 = _sparse_case()
    h = bound.bit_fractions(3).to(T.dtype)
    z = torch.randn(*U.shape, 3, dtype=T.dtype, generator=torch.Generator().manual_seed(2))
    found = []
    for kernels in (form.of(T), T):
        logits = z.clone().requires_grad_()
        J = support.straight_through_bound(U, logits.softmax(-1), kernels, s0, h)
        J.sum().backward()
        found.append((J.detach(), logits.grad))
    for a, b in zip(*found, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-8, atol=1e-12)
    torch.testing.assert_close(found[0][0], support.hard_bound(U, T, s0, h))


def test_the_pairs_decoder_keys_only_the_transitions_that_can_happen():
    from act2comm.coder.decoder import Decoder
    from act2comm.coder.layers import StateFeatures
    from act2comm.coder.spec import CodeSpec

    T = _sparse_case()[0]
    keys, (S, X, _) = support.pair_keys(T), T.shape
    assert support.pair_keys(torch.tensor(make_env("catch_ball").T)) is None
    spec, features = CodeSpec.create(6, 3, 0.5), StateFeatures("onehot", S, X, None)
    small = Decoder(spec, features, 16, 1, 2, "pairs", keys)
    full = Decoder(spec, features, 16, 1, 2, "pairs")
    assert small.embed.num_embeddings == spec.steps_per_round * len(keys) < S * S
    steps = torch.arange(spec.steps_per_round)[:, None]
    with torch.no_grad():
        full.embed.weight[(steps * S * S + keys).flatten()] = small.embed.weight
    gen, states = torch.Generator().manual_seed(0), [torch.randint(0, S, (64,))]
    for _ in range(spec.n):
        x = torch.randint(0, X, (64,), generator=gen)
        states.append(torch.multinomial(T[states[-1], x], 1, generator=gen)[:, 0])
    states = torch.stack(states, 1)
    torch.testing.assert_close(small.round_rows(states), full.round_rows(states))
