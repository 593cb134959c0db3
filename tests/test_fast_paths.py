"""The fast forms compute what their references compute: the written-out transformer layer
(``model.net.fast_path``) trains to the same losses and parameters as torch's layers, and the
fast decoders decode the same bits as their reference forms (act2comm/bench/reference.py)."""

from functools import partial

import numpy as np
import pytest
import torch

from act2comm.bench.reference import (
    ReferenceCodebookDecoder,
    ReferencePosteriorMatching,
    ReferenceRandomCode,
)
from act2comm.coder.attention import self_attention
from act2comm.coder.layers import transformer
from act2comm.coder.spec import CodeSpec
from act2comm.envs import make_env
from act2comm.schemes import kernels
from act2comm.schemes.map_decoder import CodebookDecoder
from act2comm.schemes.posterior_matching import PosteriorMatching
from act2comm.schemes.random_code import RandomCode
from act2comm.theory import capacity
from act2comm.training.run import build, compose_config
from tests.helpers.runs import fit_quietly

SEARCH = ("model.loss.encoder=search", "model.search.messages=4", "model.search.anchor=1.0")


def test_the_written_out_layer_is_torch_s_layer():
    """Same parameters, same function, with and without hidden keys, forward and backward."""
    torch.manual_seed(0)
    net = transformer(32, 2, 4)
    x = torch.randn(64, 4, 32, requires_grad=True)
    hidden = torch.arange(4)[None, :] > torch.randint(0, 4, (64, 1))
    outputs = []
    for fast in (False, True):
        net.fast = fast
        y = net(x, src_key_padding_mask=hidden)
        (grad,) = torch.autograd.grad(y.square().sum(), x)
        outputs.append((y, grad))
    (y0, g0), (y1, g1) = outputs
    torch.testing.assert_close(y1, y0, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(g1, g0, rtol=1e-5, atol=1e-5)


def _tensor_attention(
    qkv: torch.Tensor, heads: int, hidden: torch.Tensor, causal: bool
) -> torch.Tensor:
    N, L, d = qkv.shape[0], qkv.shape[1], qkv.shape[2] // 3
    q, k, v = qkv.view(N, L, 3, heads, d // heads).permute(2, 0, 3, 1, 4)
    scores = (q * (d // heads) ** -0.5) @ k.transpose(-1, -2)
    scores = scores.masked_fill(hidden[:, None, None, :], float("-inf"))
    if causal:
        scores = scores.masked_fill(torch.ones(L, L, dtype=torch.bool).triu(1), float("-inf"))
    return (scores.softmax(-1) @ v).transpose(1, 2).reshape(N, L, d)


@pytest.mark.parametrize("length", [4, 12], ids=["compiled", "fused"])
@pytest.mark.parametrize("causal", [False, True])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_the_compiled_attention_is_the_tensor_form(dtype, causal, length):
    """Forward and gradient against torch's products and softmax, with hidden keys, and
    with the keys after each query left out (``causal``); short sequences by the compiled
    loop, long ones (beyond ``SHORT``) by torch's fused kernel."""
    torch.manual_seed(1)
    qkv = torch.randn(40, length, 3 * 16, dtype=dtype, requires_grad=True)
    hidden = torch.arange(length)[None, :] > torch.randint(0, length, (40, 1))  # key 0 seen
    y = self_attention(qkv, 2, hidden, causal)
    y_ref = _tensor_attention(qkv, 2, hidden, causal)
    tol = 1e-6 if dtype == torch.float32 else 1e-13
    torch.testing.assert_close(y, y_ref, rtol=tol, atol=tol)
    w = torch.randn_like(y)
    (g,), (g_ref,) = (torch.autograd.grad((out * w).sum(), qkv) for out in (y, y_ref))
    torch.testing.assert_close(g, g_ref, rtol=10 * tol, atol=10 * tol)
    small = torch.randn(3, length, 12, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda x: self_attention(x, 2, hidden[:3], causal), (small,))


def _three_iterations(fast: bool, extra: tuple) -> tuple[dict, dict]:
    config = compose_config(
        "+experiment=wheel",
        "data.batch_size=64",
        f"model.net.fast_path={str(fast).lower()}",
        *extra,
    )
    module, data = build(config)
    trainer = fit_quietly(module, data, 3, limit_val_batches=0)
    losses = {k: float(v) for k, v in trainer.callback_metrics.items() if "loss" in k or "L_" in k}
    return losses, {k: v.detach().clone() for k, v in module.state_dict().items()}


def _without_key_bias(params: dict) -> dict:
    """The attention's key bias adds q . b_k to every score of a query, which the softmax
    ignores: its gradient is zero in exact arithmetic, so Adam's steps on it follow the
    rounding of each path (both stay at |b_k| ~ 1e-2, with no effect on any output).
    Everything else is compared."""
    out = dict(params)
    for key, value in params.items():
        if key.endswith("in_proj_bias"):
            d = value.shape[0] // 3
            out[key] = torch.cat([value[:d], value[2 * d :]])  # the query and value biases
    return out


@pytest.mark.parametrize("extra", [(), SEARCH], ids=["critic", "search"])
def test_the_fast_path_trains_as_the_reference(extra):
    """On a fixed seed, three iterations (critic inner steps, encoder step, decoder steps)
    end with the same losses and parameters, within 1e-5 relative."""
    (ref_losses, ref), (losses, fast) = (_three_iterations(f, extra) for f in (False, True))
    assert ref_losses and set(losses) == set(ref_losses)
    for key, value in ref_losses.items():
        assert losses[key] == pytest.approx(value, rel=1e-5, abs=1e-8), key
    assert set(fast) == set(ref)
    ref, fast = _without_key_bias(ref), _without_key_bias(fast)
    for key, value in ref.items():
        if value.is_floating_point():
            scale = float(value.norm()) or 1.0
            assert float((fast[key] - value).norm()) <= 1e-5 * scale, key
        else:
            assert torch.equal(fast[key], value), key


POINTS = [  # (env, p, k, rate, V): a noisy wheel, a deterministic ball (ties), the robot
    ("lucky_wheel", 0.2, 9, "1/3", 1.5),
    ("catch_ball", 0.0, 9, "1/3", 1.28),
    ("erratic_robot", 0.2, 9, "1/3", 0.3),
]


def _send(scheme, batch=96, seed=0):
    gen = torch.Generator().manual_seed(seed)
    bits = torch.randint(0, 2, (batch, scheme.spec.k), generator=gen)
    slots = torch.full((batch,), scheme.mdp.initial_state, dtype=torch.long)
    sent = scheme.transmit(bits, slots, gen)
    return sent, scheme.decode(sent.states)


@pytest.mark.parametrize("point", POINTS, ids=[p[0] for p in POINTS])
def test_the_fast_decoders_decode_the_bits_of_the_reference(point):
    """Codebook MAP: the same log-likelihoods bit for bit, the same decoded bits. Posterior
    matching: the same states, decision rules and posteriors bit for bit, the same bits."""
    env, p, k, rate, level = point
    mdp, spec = make_env(env, p=p), CodeSpec.create(k, 3, rate)
    policy = capacity(mdp, level).policy
    for fast, reference in (
        (RandomCode, ReferenceRandomCode),
        (partial(PosteriorMatching, form="table"), ReferencePosteriorMatching),
    ):
        a, b = (cls(mdp, spec, policy, seed=3) for cls in (reference, fast))
        (sent_a, bits_a), (sent_b, bits_b) = _send(a), _send(b)
        assert torch.equal(sent_a.states, sent_b.states)
        assert torch.equal(sent_a.U, sent_b.U)
        for rule in ("ml", "ml_bitwise"):
            assert torch.equal(bits_a[rule], bits_b[rule]), (reference.__name__, rule)
        if fast is RandomCode:
            ll = [
                cls(mdp, a.codebook, k).log_likelihood(sent_a.states)
                for cls in (ReferenceCodebookDecoder, CodebookDecoder)
            ]
            assert torch.equal(ll[0], ll[1])


@pytest.mark.parametrize("order", ["posterior", "index"])
def test_posterior_matching_keeps_the_reference_posteriors_bit_for_bit(order):
    """The compiled loops against the tensor form: the same states, actions and posteriors,
    also where messages drop out (the columns shrink) and from the states alone."""
    mdp, spec = make_env("catch_ball", p=0.2), CodeSpec.create(9, 3, "1/4")
    policy = capacity(mdp, 0.8).policy
    runs = []
    for cls in (ReferencePosteriorMatching, PosteriorMatching):
        scheme = cls(mdp, spec, policy, seed=1, order=order, form="table")
        sent, _ = _send(scheme, batch=64)
        states, u, post = scheme._last
        runs.append((sent.actions, post, scheme.posterior(states, u)))
    (actions_a, post_a, again_a), (actions_b, post_b, again_b) = runs
    assert torch.equal(actions_a, actions_b)
    assert torch.equal(post_a, post_b) and torch.equal(again_a, again_b)
    assert torch.equal(post_b, again_b)
    assert int((post_b > 0).sum(1).max()) < 2**9 // 2  # messages did drop out


def test_bitwise_map_breaks_an_exact_tie_at_random():
    """Seven equally likely messages on each side of bit 1 (the rest negligible, below the
    rounding of 7): the two halves' masses are equal, so the bit is drawn by the tie
    generator -- both values occur over many copies of the same posterior."""
    mdp = make_env("lucky_wheel")
    codebook = torch.zeros(2**5, mdp.n_states, 3, dtype=torch.long)
    decoder = CodebookDecoder(mdp, codebook, 5, seed=0)
    ll = torch.full((2**5,), -50.0, dtype=torch.float64)
    bit1 = (torch.arange(2**5) >> 3) & 1  # bit j = 1 of k = 5, most significant first
    ll[torch.nonzero(bit1 == 0)[:7, 0]] = 0.0
    ll[torch.nonzero(bit1 == 1)[-7:, 0]] = 0.0
    decided = decoder.bitwise_map(ll.expand(200, -1).clone())[:, 1]
    assert 0 < int(decided.sum()) < 200


@pytest.mark.parametrize("env", ["lucky_wheel", "catch_ball", "erratic_robot"])
def test_the_compiled_rollout_is_the_step_by_step_channel(env):
    """EASChannel.rollout (a compiled loop) against EASChannel.step applied step by step to
    the same uniforms: the same states and actions."""
    from act2comm.channel import EASChannel

    mdp = make_env(env, p=0.2)
    channel, gen = EASChannel(mdp), torch.Generator().manual_seed(5)
    B, n = 300, 17
    U = torch.randint(0, mdp.n_actions, (B, mdp.n_states, n), generator=gen)
    s0 = torch.randint(0, mdp.n_states, (B,), generator=gen)
    states, actions = channel.rollout(s0, U, torch.Generator().manual_seed(9))
    again = torch.Generator().manual_seed(9)
    u = torch.rand(B, n, generator=again, dtype=torch.float64)
    s = s0
    for t in range(n):
        x = U[torch.arange(B), s, t]
        assert torch.equal(actions[:, t], x)
        s = channel.step(s, x, u[:, t])
        assert torch.equal(states[:, t + 1], s)
    assert torch.equal(states[:, 0], s0)


@pytest.mark.parametrize("largest", [127, 128])
def test_the_compiled_codebook_holds_every_action(largest):
    """int8 while the actions fit in it, int16 from action 128 on: the values unchanged."""
    codebook = torch.randint(0, largest + 1, (8, 3, 5), generator=torch.Generator().manual_seed(0))
    codebook[0, 0, 0] = largest
    rules = kernels.as_rules(codebook)
    assert rules.dtype == (np.int8 if largest < 128 else np.int16)
    assert (torch.from_numpy(rules.astype(np.int64)) == codebook.permute(1, 2, 0)).all()


@pytest.mark.parametrize("by_posterior", [True, False])
def test_the_merge_keeps_only_the_live_columns_by_posterior_then_column(by_posterior):
    """Each group's posteriors scaled by a factor of its own, one group's by 0: the merge
    gives ``order[b, :alive[b]]`` as every column of nonzero posterior, posterior
    descending, ties by column, as a sort would (or in column order, ``order=index``); the
    zeros leave it."""
    gen = np.random.default_rng(0)
    B, W, X = 6, 40, 3
    before = gen.choice([0.25, 0.5, 1.0], size=(B, W))
    order = np.stack([np.lexsort((np.arange(W), -row)) for row in before])
    x = gen.integers(0, X, size=(B, W))
    post = before * np.array([0.0, 0.5, 2.0])[x]
    alive, z, members = np.full(B, W), np.ones(B), np.empty((B, W), np.int64)
    kernels.matching_order(post, order, alive, x, z, members, X, by_posterior)
    for b in range(B):
        live = np.flatnonzero(post[b] > 0)
        expected = live[np.lexsort((live, -post[b, live]))] if by_posterior else live
        assert 0 < alive[b] == len(live) < W
        assert (order[b, : alive[b]] == expected).all()
