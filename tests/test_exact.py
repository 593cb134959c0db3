"""The core maths against independent references: exact values, not "lo < p < hi".

Each test here is written so that a small plausible bug in the code it covers makes it fail
(the reward read at s_{t+1}, a reused uniform, an interval at the wrong level, a max for a
sum, a critic fitted to the wrong targets, ...)."""

import itertools
from types import SimpleNamespace

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from lightning.pytorch.strategies import SingleDeviceStrategy
from scipy.stats import binomtest
from scipy.stats import t as student_t

from act2comm.channel import EASChannel
from act2comm.coder.quantizer import soft_actions
from act2comm.evaluation.stats import ber_interval, clopper_pearson, mean_interval
from act2comm.mdp import TabularMDP
from act2comm.schemes.map_decoder import CodebookDecoder


def two_state_mdp(p: float = 0.5) -> TabularMDP:
    """Action 0: a fair coin for the next state (p), action 1: stay."""
    T = np.zeros((2, 2, 2))
    T[:, 0] = [1 - p, p]
    T[0, 1, 0] = T[1, 1, 1] = 1.0
    return TabularMDP(T, np.array([[1.0, 2.0], [10.0, 20.0]]))


# --- the channel ----------------------------------------------------------------------------


def test_rewards_are_read_at_the_state_the_action_was_played_in():
    channel = EASChannel(two_state_mdp())
    states = torch.tensor([[0, 1, 1], [1, 0, 0]])
    actions = torch.tensor([[1, 0], [0, 1]])
    assert channel.rewards(states, actions).tolist() == [[2.0, 10.0], [10.0, 2.0]]


def test_each_step_of_a_rollout_draws_its_own_uniform():
    """Under action 0 the next state is a fair coin whatever the state: steps are
    independent, so consecutive steps agree half the time (a reused uniform: always)."""
    channel = EASChannel(two_state_mdp())
    B, n = 20000, 6
    U = torch.zeros(B, 2, n, dtype=torch.long)
    states, actions = channel.rollout(torch.zeros(B, dtype=torch.long), U, torch.Generator())
    assert actions.eq(0).all()
    s = states[:, 1:].float()
    assert s.mean(0).sub(0.5).abs().max() < 0.02  # each step's marginal: 1/2
    agree = (states[:, 1:-1] == states[:, 2:]).float().mean(0)
    assert agree.sub(0.5).abs().max() < 0.02


def test_the_rollout_plays_the_codeword_entry_of_the_current_state_and_step():
    mdp = two_state_mdp(p=1.0)  # action 0 always moves to state 1; action 1 stays
    U = torch.tensor([[[1, 0, 1], [0, 1, 1]]])  # row s, column t
    states, actions = EASChannel(mdp).rollout(torch.tensor([0]), U, torch.Generator())
    # t=0: s=0 plays U[0,0]=1 (stay 0); t=1: s=0 plays U[0,1]=0 -> 1; t=2: s=1 plays U[1,2]=1
    assert states.tolist() == [[0, 0, 1, 1]] and actions.tolist() == [[1, 0, 1]]


# --- statistics -----------------------------------------------------------------------------


@pytest.mark.parametrize("errors,trials", [(0, 50), (1, 50), (7, 100), (50, 1000), (99, 100)])
def test_clopper_pearson_is_scipy_s_exact_interval(errors, trials):
    ref = binomtest(errors, trials).proportion_ci(confidence_level=0.95, method="exact")
    assert clopper_pearson(errors, trials) == pytest.approx((ref.low, ref.high), rel=1e-9)


def test_mean_interval_is_the_student_t_interval():
    x = np.random.default_rng(0).normal(1.0, 2.0, 30)
    sem = x.std(ddof=1) / np.sqrt(len(x))
    ref = student_t.interval(0.95, len(x) - 1, loc=x.mean(), scale=sem)
    assert mean_interval(x) == pytest.approx(ref, rel=1e-12)


def test_the_ber_bootstrap_is_a_95_percent_interval():
    """With many messages the bootstrap over messages is the normal interval of the mean of
    per-message error counts: half-width 1.96 standard errors (90% would be 1.64)."""
    e = np.random.default_rng(1).poisson(0.3, 40000)
    lo, hi = ber_interval(e, 12, resamples=4000)
    half = 1.959964 * e.std(ddof=1) / np.sqrt(len(e)) / 12
    assert (hi - lo) / 2 == pytest.approx(half, rel=0.04)
    assert (lo + hi) / 2 == pytest.approx(e.mean() / 12, rel=0.01)


# --- exact MAP ------------------------------------------------------------------------------


def brute_force_log_likelihood(mdp, codebook, states):
    """log P(s_1..s_n | s_0, m) by a loop over messages and steps."""
    out = np.zeros((len(states), len(codebook)))
    for b, seq in enumerate(states.tolist()):
        for m, U in enumerate(codebook.tolist()):
            p = 1.0
            for t in range(len(seq) - 1):
                p *= mdp.T[seq[t], U[seq[t]][t], seq[t + 1]]
            out[b, m] = np.log(p) if p > 0 else -np.inf
    return out


def test_map_decoders_against_brute_force_posteriors():
    """Block MAP is the most likely message; bitwise MAP each bit's larger marginal (a sum
    over the messages, not the bits of the block MAP message: the instances include ones
    where the two differ)."""
    rng = np.random.default_rng(2)
    k, n = 4, 6
    T = rng.dirichlet(np.ones(3), size=(3, 2))  # dense: every sequence is possible
    mdp = TabularMDP(T, np.zeros((3, 2)))
    codebook = torch.tensor(rng.integers(0, 2, (2**k, 3, n)))
    decoder = CodebookDecoder(mdp, codebook, k)
    states = torch.tensor(rng.integers(0, 3, (300, n + 1)))
    ll = brute_force_log_likelihood(mdp, codebook, states)
    assert decoder.log_likelihood(states).numpy() == pytest.approx(ll, rel=1e-9)
    bits = np.array(list(itertools.product([0, 1], repeat=k)))  # message m's bits, MSB first
    post = np.exp(ll - ll.max(1, keepdims=True))
    post /= post.sum(1, keepdims=True)
    p_one = post @ bits  # (B, k): P(bit j = 1 | states)
    decoded = decoder.decode(states)
    top2 = np.sort(ll, 1)[:, -2:]
    unique = top2[:, 1] - top2[:, 0] > 1e-9  # ties are broken at random
    assert unique.mean() > 0.5
    assert np.array_equal(decoded["ml"].numpy()[unique], bits[ll.argmax(1)][unique])
    clear = np.abs(p_one - 0.5) > 1e-9
    assert np.array_equal(decoded["ml_bitwise"].numpy()[clear], (p_one > 0.5)[clear])
    differ = (decoded["ml"] != decoded["ml_bitwise"]).numpy() & clear & unique[:, None]
    assert differ.any()  # the two rules do differ here


@pytest.mark.parametrize("attention", ["prefix", "causal"])
def test_the_prefix_tree_gives_a_feedback_code_its_exact_likelihoods(attention):
    """Every candidate's likelihood from the tree equals the one found by replaying that
    candidate step by step through the plug-in path (round_rules) on the observed states;
    the causal encoder's tree grows children from their parents' cached keys and values."""
    from act2comm.schemes.map_decoder import all_messages

    attend = f"model.net.encoder_attention={attention}"
    module, _ = tiny_module("env=lucky_wheel", "code.rate=1/3", attend)
    scheme = module.eval().scheme()
    spec, T = scheme.spec, scheme.mdp.T
    gen = torch.Generator().manual_seed(2)
    bits = torch.randint(0, 2, (4, spec.k), generator=gen)
    sent = scheme.transmit(bits, torch.zeros(4, dtype=torch.long), gen)
    ll = scheme.map_decoder.log_likelihood(sent.states)
    assert ll.shape == (4, 2**spec.k)
    steps, weights = spec.steps_per_round, 2 ** torch.arange(spec.k - 1, -1, -1)
    for b in range(4):
        s = sent.states[b].tolist()
        sent_m = int((bits[b] * weights).sum())
        for m in range(2**spec.k):
            candidate, actions, logp = all_messages(spec.k)[m], [], 0.0
            for t in range(spec.n):
                if t % steps == 0:
                    U = scheme.round_rules(candidate, s, actions)
                actions.append(int(U[s[t], t % steps]))
                with np.errstate(divide="ignore"):
                    logp += np.log(T[s[t], actions[-1], s[t + 1]])
            assert ll[b, m].item() == pytest.approx(logp, abs=1e-9)
            if m == sent_m:
                assert actions == sent.actions[b].tolist()
    decoded = scheme.map_decoder.decode(sent.states)["ml"]
    unique = (ll == ll.max(1, keepdim=True).values).sum(1) == 1
    best = all_messages(spec.k)[ll.argmax(1)]
    assert decoded.shape == (4, spec.k) and torch.equal(decoded[unique], best[unique])


def _sent_through_a_feedback_code(messages: int):
    module, _ = tiny_module("env=lucky_wheel", "code.k=9", "code.rate=1/3")
    scheme = module.eval().scheme()
    gen = torch.Generator().manual_seed(5)
    for weight in scheme.encoder.parameters():  # an untrained encoder plays alike for all
        weight.data.normal_(0.0, 1.0, generator=gen)
    bits = torch.randint(0, 2, (messages, scheme.spec.k), generator=gen)
    return scheme, scheme.transmit(bits, torch.zeros(messages, dtype=torch.long), gen).states


def test_the_beam_at_full_width_is_the_exact_prefix_tree():
    """W = 2^(k - mu) keeps every prefix: the leaves are the exact table's finite entries and
    both rules decide as exact MAP: a most likely message, and each bit as exact bitwise MAP
    wherever its marginals are not tied (this wheel's likelihoods tie often)."""
    from act2comm.schemes.map_decoder import BeamDecoder, all_messages

    scheme, states = _sent_through_a_feedback_code(48)
    spec = scheme.spec
    ll = scheme.map_decoder.log_likelihood(states)
    beam = BeamDecoder(scheme.encoder, scheme.mdp, 2 ** (spec.k - spec.mu), seed=3)
    owner, bits, leaf_ll = beam.tree.leaves(states)
    index = (bits * 2 ** torch.arange(spec.k - 1, -1, -1)).sum(1)
    assert torch.equal(leaf_ll, ll[owner, index])  # the same numbers, not only close
    assert len(owner) == int((ll > -torch.inf).sum())  # and every finite candidate
    decoded = beam.decode(states)
    chosen = (decoded["beam"] * 2 ** torch.arange(spec.k - 1, -1, -1)).sum(1)
    assert torch.equal(ll[torch.arange(48), chosen], ll.max(1).values)  # a MAP message
    p = (ll - ll.max(1, keepdim=True).values).exp()
    one = p @ all_messages(spec.k).double()
    zero = p.sum(1, keepdim=True) - one
    clear = (one - zero).abs() > 1e-9 * p.sum(1, keepdim=True)
    assert clear.sum() > 100 and torch.equal(
        decoded["beam_bitwise"][clear], (one > zero)[clear].long()
    )


@pytest.mark.parametrize("width", [1, 3])
def test_a_narrow_beam_expands_each_sequences_most_likely_prefixes(width):
    """Each round keeps each received sequence's W most likely prefixes (ties: the earlier
    prefix); every leaf has its exact likelihood; a sequence keeps at most W 2^mu leaves."""
    from act2comm.schemes.map_decoder import BeamDecoder, _top_per_owner

    gen = torch.Generator().manual_seed(0)
    owner = torch.randint(0, 5, (60,), generator=gen)
    ll = torch.randint(-4, 0, (60,), generator=gen).double()  # many ties
    kept = _top_per_owner(owner, ll, width)
    for o in range(5):
        mine = [i for i in range(60) if owner[i] == o]
        want = sorted(mine, key=lambda i: (-ll[i].item(), i))[:width]
        assert [i for i in kept.tolist() if owner[i] == o] == want
    assert owner[kept].tolist() == sorted(owner[kept].tolist())
    scheme, states = _sent_through_a_feedback_code(16)
    spec = scheme.spec
    exact = scheme.map_decoder.log_likelihood(states)
    owner, bits, leaf_ll = BeamDecoder(scheme.encoder, scheme.mdp, width).tree.leaves(states)
    index = (bits * 2 ** torch.arange(spec.k - 1, -1, -1)).sum(1)
    assert torch.equal(leaf_ll, exact[owner, index])
    assert torch.bincount(owner, minlength=16).max() <= width * 2**spec.mu


# --- the losses of Algorithm 1 ----------------------------------------------------------------


def tiny_module(*overrides):
    from act2comm.training.run import build, compose_config

    config = compose_config(
        "env=catch_ball",
        "code.k=6",
        "code.rate=1/2",
        "data.batch_size=64",
        "model.loss.s_in=4",
        *overrides,
    )
    module, data = build(config)
    module.manual_backward = lambda loss: loss.backward()  # no Trainer here: its parts
    module.toggle_optimizer = module.untoggle_optimizer = lambda opt: None
    module._trainer = SimpleNamespace(strategy=SingleDeviceStrategy())
    return module, data


def test_the_played_control_loss_reads_z_at_the_state_each_action_was_played_in():
    module, _ = tiny_module("model.control.of=played", "model.loss.gamma=7")
    B, S, n, X = 5, module.mdp.n_states, module.spec.n, module.mdp.n_actions
    gen = torch.Generator().manual_seed(0)
    Z = torch.randn(B, S, n, generator=gen)
    states = torch.randint(0, S, (B, n + 1), generator=gen)
    sums, visits = torch.zeros(S, X), torch.zeros(S)
    for b, t in itertools.product(range(B), range(n)):
        s = int(states[b, t])
        sums[s] += soft_actions(Z[b, s, t], X, 7.0)
        visits[s] += 1
    f = sums / visits.clamp_min(1)[:, None]
    ref = ((visits / visits.sum())[:, None] * (f - module.target) ** 2).mean(1).sum()
    assert module.control(Z, states, module.target).item() == pytest.approx(ref.item(), rel=1e-6)


def test_critic_steps_fit_the_frozen_decoder_on_the_neighbours():
    """L_cn (the critic's MSE to the decoder's logits on Z + W) falls over the inner steps;
    the decoder's logits are scaled up so that a critic fitted to anything else cannot."""
    from act2comm.coder.quantizer import quantize
    from act2comm.coder.system import message_blocks

    module, data = tiny_module("model.optim.lr_critic=3e-3")
    with torch.no_grad():
        for p in module.decoder.parameters():
            p.mul_(3.0)
    bits = data.sample_messages()
    message = message_blocks(bits, module.spec)
    s0, gen = data.slots, torch.Generator().manual_seed(1)
    Z = data.send(module.encoder, message).Z

    def held_out_loss():
        W = torch.randn(Z.shape, generator=torch.Generator().manual_seed(9)) * 0.1**0.5
        states, _ = module.channel.rollout(s0, quantize(Z + W, module.mdp.n_actions), gen)
        with torch.no_grad():
            target = module.decoder(states)
            return F.mse_loss(module.critic(Z + W), target).item()

    opt = torch.optim.Adam(module.critic.parameters(), lr=3e-3)
    before = held_out_loss()
    for _ in range(30):
        module._critic_steps(opt, Z, data)
    assert held_out_loss() < 0.5 * before


def test_an_encoder_step_through_a_fixed_critic_lowers_l_com():
    from act2comm.coder.encoder import belief_map
    from act2comm.coder.system import block_labels, message_blocks

    module, data = tiny_module("model.optim.lr_encoder=1e-2")
    module._critic_steps = lambda *a: torch.tensor(0.0)  # the critic stays as it is
    bits = data.sample_messages()
    message, labels = message_blocks(bits, module.spec), block_labels(bits, module.spec)
    main = data.send(module.encoder, message)
    rounds = list(range(module.spec.rounds))

    def l_com():
        with torch.no_grad():
            Z = belief_map(module.encoder.beliefs(message, main.feedback, rounds))
            return F.cross_entropy(module.critic(Z).flatten(0, 1), labels.flatten()).item()

    opt = torch.optim.SGD(module.encoder.parameters(), lr=1e-2)
    before = l_com()
    for _ in range(5):
        module._encoder_phase(None, opt, message, labels, main, data)
    assert l_com() < before - 1e-4


# --- the capacity-reward trade-off ------------------------------------------------------------


@pytest.mark.parametrize(
    "env,kw,level", [("lucky_wheel", {}, 1.5), ("catch_ball", {"p": 0.2}, 0.8)]
)
def test_the_lemma_2_certificate_closes_on_the_reward_constrained_set(env, kw, level):
    """At the solution of C(V) the tangent bound max_{u in W_V} l(u, w) (Lemma 2 (ii)) equals
    C(V): the gap is the Frank-Wolfe duality gap. Taken over W instead of W_V, the bound is
    the slope toward higher-information, lower-reward measures and stays well above."""
    from act2comm.envs import make_env
    from act2comm.theory import capacity

    point = capacity(make_env(env, **kw), level)
    assert point.reward >= level - 1e-6
    assert point.upper_bound_bits - point.capacity_bits < 1e-4
    assert point.capacity_bits < capacity(make_env(env, **kw)).capacity_bits - 0.05  # binding


def test_an_absorbing_start_state_gives_v_star_and_c_from_the_start_state():
    """s_0 absorbs (reward 1); states 1 and 2 form a rich part with reward 5 that s_0 never
    reaches: V* = 1 and C = 0 from s_0, not the rich part's values."""
    from act2comm.theory import capacity, solve_optimum

    T = np.zeros((3, 2, 3))
    T[0, :, 0] = 1.0
    T[1, 0, 1] = T[2, 0, 2] = 1.0  # action 0 stays, action 1 swaps 1 and 2
    T[1, 1, 2] = T[2, 1, 1] = 1.0
    r = np.array([[1.0, 1.0], [5.0, 5.0], [5.0, 5.0]])
    with pytest.warns(UserWarning, match="reachable from the initial state"):
        assert solve_optimum(TabularMDP(T, r, initial_state=0)).value == pytest.approx(1.0)
        assert capacity(TabularMDP(T, r, initial_state=0)).capacity_bits == pytest.approx(
            0, abs=1e-6
        )
        rich = TabularMDP(T, r, initial_state=1)
        assert solve_optimum(rich).value == pytest.approx(5.0)
        assert capacity(rich).capacity_bits == pytest.approx(1.0, abs=1e-4)  # one bit a step


# --- small exact cases the rest leaves open ---------------------------------------------------


def test_interval_edge_cases_exactly():
    assert clopper_pearson(10, 10) == pytest.approx((0.025 ** (1 / 10), 1.0))  # all wrong
    assert ber_interval(np.zeros(600, int), 12) == (0.0, 3 / 600)  # rule of three
    e = np.random.default_rng(3).poisson(0.2, 500)
    assert ber_interval(e, 12) == ber_interval(e, 12)  # seeded: the same every time
    assert mean_interval(np.array([0.7])) == (-np.inf, np.inf)  # one slot: no interval
    lo, hi = mean_interval(np.array([0.0, 1.0]))
    assert np.isfinite(lo) and np.isfinite(hi)


def test_the_rollout_is_a_function_of_its_generator_alone():
    channel = EASChannel(two_state_mdp())
    U = torch.zeros(64, 2, 8, dtype=torch.long)
    s0 = torch.zeros(64, dtype=torch.long)
    a = channel.rollout(s0, U, torch.Generator().manual_seed(5))[0]
    torch.manual_seed(0)  # the global generator must play no part
    b = channel.rollout(s0, U, torch.Generator().manual_seed(5))[0]
    c = channel.rollout(s0, U, torch.Generator().manual_seed(6))[0]
    assert torch.equal(a, b) and not torch.equal(a, c)


def test_quantizer_frequencies_and_soft_actions_by_formula():
    from act2comm.coder.quantizer import hard_frequencies, played_counts

    U = torch.tensor([[[0, 0, 1, 0], [1, 1, 1, 1], [0, 0, 0, 0]]])  # action 2 never played
    f = hard_frequencies(U, 3)
    assert f.shape == (1, 3, 3) and f[0].tolist() == [[0.75, 0.25, 0], [0, 1, 0], [1, 0, 0]]
    Z, X, gamma = torch.tensor([-1.0, 0.3, 2.0]), 3, 4.0
    a = X * torch.sigmoid(Z)
    G = [torch.ones(3)] + [torch.sigmoid(gamma * (a - x)) for x in (1, 2)] + [torch.zeros(3)]
    ref = torch.stack([G[x] - G[x + 1] for x in range(X)], -1)
    assert torch.allclose(soft_actions(Z, X, gamma), ref, atol=1e-7)
    A = torch.eye(3)[torch.tensor([[0, 2, 2]])]  # (1, 3, 3): actions 0, 2, 2
    sums, visits = played_counts(A, torch.tensor([[0, 1, 1]]), 4)  # state 3 never visited
    assert (
        visits.tolist() == [1, 2, 0, 0] and sums.tolist()[1] == [0, 0, 2] and sums.shape == (4, 3)
    )


def test_map_refuses_more_than_its_limit_and_breaks_ties_by_its_own_seed():
    from act2comm.errors import ConfigError
    from act2comm.schemes.map_decoder import MapDecoder, all_messages, check_enumerable

    check_enumerable(16)
    with pytest.raises(ConfigError, match="k = 17 > 16"):
        check_enumerable(17)
    assert all_messages(3, limit=3).shape == (8, 3)
    with pytest.raises(ConfigError):
        all_messages(4, limit=3)
    ll = torch.zeros(4000, 8, dtype=torch.float64)  # every message equally likely
    torch.manual_seed(0)
    a, b, c = MapDecoder(3, seed=1), MapDecoder(3, seed=1), MapDecoder(3, seed=2)
    block = a.block_map(ll)
    assert torch.equal(block, b.block_map(ll)) and not torch.equal(block, c.block_map(ll))
    counts = torch.bincount((block * torch.tensor([4, 2, 1])).sum(1), minlength=8)
    assert counts.min() > 4000 / 8 * 0.8  # ties broken uniformly over the tied messages
    bits = a.bitwise_map(ll)
    assert torch.equal(bits, b.bitwise_map(ll))
    assert abs(bits.float().mean().item() - 0.5) < 0.03
