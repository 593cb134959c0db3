"""The Act2Comm coder's parts: sizes, quantizer, f_hat, channel statistics, round-by-round
encoding, Lookahead, metrics."""

import numpy as np
import pytest
import torch
from scipy.stats import chisquare

from act2comm.channel import EASChannel
from act2comm.coder.build import networks, problem_from_config
from act2comm.coder.critic import Critic
from act2comm.coder.decoder import Decoder
from act2comm.coder.encoder import Encoder, belief_map
from act2comm.coder.layers import StateFeatures
from act2comm.coder.quantizer import (
    hard_frequencies,
    played_counts,
    played_mse,
    quantize,
    soft_frequencies,
)
from act2comm.coder.spec import CodeSpec
from act2comm.coder.system import block_labels, labels_to_bits, message_blocks, transmit
from act2comm.envs import make_env
from act2comm.errors import ConfigError
from act2comm.training.lookahead import Lookahead
from act2comm.training.metrics import BitErrorRate, BlockErrorRate
from act2comm.training.run import compose_config

PAPER_COUNTS = {"encoder": 32_244, "decoder": 50_536, "critic": 7_568}


def count(module) -> int:
    return sum(p.numel() for p in module.parameters())


def test_parameter_counts_at_the_papers_robot_configuration():
    spec = CodeSpec.create(12, 3, "1/3")
    features = StateFeatures("index", 16, 5, None)
    ours = {
        "encoder": count(Encoder(spec, 16, features)),
        "decoder": count(Decoder(spec, features)),
        "critic": count(Critic(spec, 16)),
    }
    for name, n in ours.items():
        print(f"{name}: ours {n / 1e3:.1f}k, paper {PAPER_COUNTS[name] / 1e3:.1f}k")
        assert abs(n - PAPER_COUNTS[name]) / PAPER_COUNTS[name] < 0.15


def test_code_spec_sizes_and_errors():
    spec = CodeSpec.create(12, 3, "1/3")
    assert (spec.n, spec.rounds, spec.steps_per_round, spec.n_symbols) == (36, 4, 9, 8)
    assert CodeSpec.create(12, 3, 0.5).n == 24
    for bad in [(12, 5, "1/3"), (12, 3, "0.3333"), (12, 3, "2"), (12, 3, "a/b"), (0, 3, "1/2")]:
        with pytest.raises(ConfigError):
            CodeSpec.create(*bad)


def test_quantizer_edges():
    X = 3
    Z = torch.tensor([-1e4, 1e4, float("inf"), 0.0])
    np.testing.assert_array_equal(quantize(Z, X), [0, 2, 2, 1])
    # at the thresholds sigmoid(Z) = x / X, floor gives x (and never X)
    x = torch.arange(1, X, dtype=torch.float64)
    edge = torch.logit(x / X) + 1e-9
    np.testing.assert_array_equal(quantize(edge, X), [1, 2])
    np.testing.assert_array_equal(quantize(edge - 2e-9, X), [0, 1])


def test_soft_frequencies_converge_to_hard_ones_as_gamma_grows():
    torch.manual_seed(0)
    X = 5
    # a hand-made Z whose entries sit away from the quantizer's thresholds
    levels = torch.tensor([0.5, 1.5, 2.5, 3.5, 4.5]) / X
    Z = torch.logit(levels[torch.randint(0, X, (2, 4, 30))])
    f_U = hard_frequencies(quantize(Z, X), X)
    errors = [(soft_frequencies(Z, X, g) - f_U).abs().max().item() for g in (1, 10, 100)]
    assert errors[0] > errors[1] > errors[2] and errors[2] < 1e-6
    np.testing.assert_allclose(soft_frequencies(Z, X, 10).sum(-1), 1.0, atol=1e-6)


def test_played_counts_and_mse_count_the_actions_on_the_path():
    # two messages, three steps; states visited 0,0,2 and 2,2,2; actions 1,0,1 and 0,0,1
    states = torch.tensor([[0, 0, 2], [2, 2, 2]])
    A = torch.nn.functional.one_hot(torch.tensor([[1, 0, 1], [0, 0, 1]]), 2).float()
    sums, visits = played_counts(A, states, n_states=3)
    np.testing.assert_allclose(sums, [[1, 1], [0, 0], [2, 2]])
    np.testing.assert_allclose(visits, [2, 0, 4])  # state 1 unvisited
    pi = torch.tensor([[1.0, 0.0], [0.3, 0.7], [0.5, 0.5]])
    # state 0 plays (1/2, 1/2) against (1, 0): 0.25 per action, weight 2/6; state 2 matches
    np.testing.assert_allclose(played_mse(sums, visits, pi), 0.25 * 2 / 6, rtol=1e-6)
    # a codeword whose rows match pi = (1/2, 1/2) but whose path plays action 1 only: f_U
    # says nothing is wrong, the played frequencies see it
    U = torch.tensor([[[1, 0, 1, 0], [0, 1, 0, 1]]])  # (1, S=2, n=4), rows half 0, half 1
    path = torch.tensor([[0, 1, 0, 1]])  # s_t chosen so that U[s_t, t] = 1 every step
    played = U[0, path[0], torch.arange(4)][None]
    np.testing.assert_allclose(hard_frequencies(U, 2)[0], [[0.5, 0.5], [0.5, 0.5]])
    sums, visits = played_counts(torch.nn.functional.one_hot(played, 2).float(), path, 2)
    np.testing.assert_allclose(sums / visits[:, None], [[0.0, 1.0], [0.0, 1.0]])


def test_channel_statistics_match_T():
    mdp = make_env("erratic_robot")
    channel = EASChannel(mdp)
    gen = torch.Generator().manual_seed(0)
    N = 40_000
    for s, x in [(0, 1), (6, 3), (10, 0)]:
        nxt = channel.step(
            torch.full((N,), s),
            torch.full((N,), x),
            torch.rand(N, generator=gen, dtype=torch.float64),
        )
        observed = np.bincount(nxt.numpy(), minlength=16)
        p = mdp.T[s, x]
        assert observed[p == 0].sum() == 0
        assert chisquare(observed[p > 0], N * p[p > 0]).pvalue > 1e-3


def test_rollout_plays_the_decision_rules():
    mdp = make_env("catch_ball", p=0.0)  # deterministic board moves
    channel = EASChannel(mdp)
    U = torch.randint(0, 3, (8, 27, 12))
    states, actions = channel.rollout(torch.full((8,), 10), U, torch.Generator().manual_seed(1))
    rows = torch.arange(8)
    for t in range(12):
        assert torch.equal(actions[:, t], U[rows, states[:, t], t])
        assert (torch.tensor(mdp.T)[states[:, t], actions[:, t], states[:, t + 1]] > 0).all()


@pytest.mark.parametrize("attention", ["prefix", "causal"])
@pytest.mark.parametrize("feedback", [True, False, "start"])
def test_round_by_round_encoding_equals_teacher_forcing(feedback, attention):
    torch.manual_seed(0)
    spec = CodeSpec.create(12, 3, "1/3")
    features = StateFeatures("onehot", 16, 5, None)
    start = feedback == "start"
    encoder = Encoder(
        spec, 16, features, feedback=bool(feedback), start_feedback=start, attention=attention
    )
    bits = torch.randint(0, 2, (32, 12))
    sent = transmit(
        encoder,
        EASChannel(make_env("erratic_robot")),
        message_blocks(bits, spec),
        torch.zeros(32, dtype=torch.long),
        torch.Generator().manual_seed(2),
    )
    Z = belief_map(encoder.beliefs(message_blocks(bits, spec), sent.feedback, [0, 1, 2, 3]))
    torch.testing.assert_close(Z, sent.Z, atol=1e-5, rtol=0)
    assert torch.equal(sent.U, quantize(sent.Z, 5))


@pytest.mark.parametrize("fast", [True, False])
def test_the_causal_encoder_sees_only_earlier_rounds(fast):
    """One causal pass gives each round the z the encoder gives run on that round's prefix
    alone, in the compiled and in torch's layers; a later round's block moves no earlier z."""
    torch.manual_seed(3)
    spec = CodeSpec.create(24, 3, "1/2")
    encoder = Encoder(spec, 9, StateFeatures("onehot", 9, 3, None), attention="causal")
    encoder.transformer.fast = fast
    message = 2.0 * torch.randint(0, 2, (16, 8, 3)) - 1
    feedback = torch.randn(16, 8, encoder.feedback_width)
    z = encoder.beliefs(message, feedback, list(range(8)))
    for tau in range(8):
        alone = encoder.beliefs(message[:, : tau + 1], feedback[:, : tau + 1], [tau])
        torch.testing.assert_close(z[:, tau], alone[:, 0], rtol=1e-5, atol=1e-5)
    later = message.clone()
    later[:, 5] = -later[:, 5]
    moved = encoder.beliefs(later, feedback, list(range(8)))
    torch.testing.assert_close(moved[:, :5], z[:, :5], rtol=0, atol=0)
    assert (moved[:, 5:] - z[:, 5:]).abs().amax() > 1e-3


def test_the_causal_encoder_is_not_the_prefix_encoder():
    """The same parameters give another function: a prefix checkpoint is not a causal one."""
    torch.manual_seed(4)
    spec = CodeSpec.create(12, 3, "1/2")
    encoder = Encoder(spec, 9, StateFeatures("onehot", 9, 3, None))
    message = 2.0 * torch.randint(0, 2, (16, 4, 3)) - 1
    feedback = torch.randn(16, 4, encoder.feedback_width)
    prefix = encoder.beliefs(message, feedback, [0, 1, 2, 3])
    encoder.causal = True
    causal = encoder.beliefs(message, feedback, [0, 1, 2, 3])
    torch.testing.assert_close(causal[:, 0], prefix[:, 0], rtol=1e-5, atol=1e-5)  # one row
    assert (causal[:, 1:] - prefix[:, 1:]).abs().amax() > 1e-3


def test_block_labels_round_trip():
    spec = CodeSpec.create(12, 3, "1/2")
    bits = torch.randint(0, 2, (50, 12))
    assert block_labels(bits, spec).max() < 8
    assert torch.equal(labels_to_bits(block_labels(bits, spec), spec), bits)


def test_lookahead_moves_slow_weights_and_round_trips():
    w = torch.nn.Parameter(torch.tensor([1.0]))
    opt = Lookahead(torch.optim.SGD([w], lr=0.1), k=2, alpha=0.5)
    for _ in range(2):
        opt.zero_grad()
        (w**2).sum().backward()  # gradient 2w
        opt.step()
    # fast: 1 -> 0.8 -> 0.64; slow: 1 + 0.5 (0.64 - 1) = 0.82, fast reset to slow
    assert w.item() == pytest.approx(0.82)
    state = opt.state_dict()
    w2 = torch.nn.Parameter(torch.tensor([5.0]))
    opt2 = Lookahead(torch.optim.SGD([w2], lr=0.1), k=2, alpha=0.5)
    opt2.load_state_dict(state)
    assert opt2.inner_steps == 2 and opt2.slow[0].item() == pytest.approx(0.82)
    fresh = Lookahead(torch.optim.SGD([torch.nn.Parameter(torch.zeros(1))], lr=0.1))
    assert Lookahead(fresh.inner).state_dict()["slow"] is None  # not stepped yet
    restored = Lookahead(torch.optim.SGD([torch.nn.Parameter(torch.zeros(1))], lr=0.1))
    restored.load_state_dict(fresh.state_dict())
    assert restored.slow is None


def test_lookahead_pulls_back_to_weights_set_after_it_was_built():
    """Lightning builds the optimizers before ``on_fit_start`` warm-starts the encoder
    (``encoder_init=simplex``): the k-th step must not pull the weights back toward the
    random initialisation."""
    encoder = torch.nn.Linear(3, 2)
    opt = Lookahead(torch.optim.SGD(encoder.parameters(), lr=0.0), k=5, alpha=0.5)
    with torch.no_grad():  # the warm start
        for p in encoder.parameters():
            p.copy_(torch.arange(p.numel(), dtype=p.dtype).reshape(p.shape) + 7.0)
    fitted = [p.detach().clone() for p in encoder.parameters()]
    for _ in range(5):
        opt.zero_grad()
        encoder(torch.ones(1, 3)).sum().backward()
        opt.step()  # lr 0: the fast weights stay, so the slow ones must equal them
    for p, q in zip(encoder.parameters(), fitted, strict=True):
        assert torch.equal(p.detach(), q)


def test_ber_and_bler():
    sent = torch.tensor([[0, 1, 1, 0], [1, 1, 1, 1]])
    decoded = torch.tensor([[0, 1, 0, 0], [1, 1, 1, 1]])
    ber, bler = BitErrorRate(), BlockErrorRate()
    ber(decoded, sent)
    bler(decoded, sent)
    assert ber.compute().item() == pytest.approx(1 / 8) and bler.compute().item() == 0.5


def test_data_module_slots_and_state():
    from act2comm.channel import EASChannel
    from act2comm.envs import make_env
    from act2comm.training.data import MessageDataModule

    channel = EASChannel(make_env("lucky_wheel"))
    for mode, expect in (("continuous", [3, 4]), ("reset", [0, 0])):
        data = MessageDataModule(channel, k=6, batch_size=2, initial_state=0, seed=1, mode=mode)
        data.advance(torch.tensor([3, 4]))
        assert data.slots.tolist() == expect
    data = MessageDataModule(channel, k=6, batch_size=2, initial_state=0, seed=1)
    state = data.state_dict()
    first = data.sample_messages()
    data.load_state_dict(state)
    assert torch.equal(data.sample_messages(), first)  # the stream resumes exactly
    with pytest.raises(ConfigError, match="data.mode"):
        MessageDataModule(channel, k=6, batch_size=2, initial_state=0, seed=1, mode="sometimes")


def test_the_pairs_decoder_input_is_a_linear_layer_on_one_hot_transitions():
    """decoder_input=pairs: a round's row is sum_t e(t, s_t, s_{t+1}); with e set to log T(s' |
    s, u_v(s, t)) in coordinate v it is each value's exact log-likelihood of the round.
    start_pairs keys e by the round's start state s_tau as well."""
    spec, mdp = CodeSpec.create(12, 3, "1/4"), make_env("catch_ball", p=0.2)
    S, steps = mdp.n_states, spec.steps_per_round
    decoder = Decoder(spec, StateFeatures("onehot", S, 3, None), decoder_input="pairs")
    gen = torch.Generator().manual_seed(1)
    code = torch.randint(0, 3, (8, S, steps), generator=gen)  # a round code u_v(s, t)
    U = code[torch.randint(0, 8, (64, spec.rounds), generator=gen)]  # (N, l, S, steps)
    U = U.permute(0, 2, 1, 3).reshape(64, S, spec.n)
    states, _ = EASChannel(mdp).rollout(torch.zeros(64, dtype=torch.long), U, gen)
    t = torch.arange(spec.n) % steps
    key = (t * S + states[:, :-1]) * S + states[:, 1:]
    one_hot = torch.nn.functional.one_hot(key, steps * S * S)
    linear = (one_hot.float() @ decoder.embed.weight).reshape(64, spec.rounds, steps, -1).sum(2)
    torch.testing.assert_close(decoder.round_rows(states), linear)
    log_T = torch.tensor(mdp.T).clamp_min(1e-30).log().float()  # (S, X, S)
    with torch.no_grad():
        weight = decoder.embed.weight.view(steps, S, S, -1)
        weight.zero_()
        here, there = torch.arange(S)[None, :, None], torch.arange(S)[None, None, :]
        for v in range(8):  # e(t, s, s')_v = log T(s' | s, u_v(s, t))
            weight[..., v] = log_T[here, code[v].T[:, :, None], there]
    rounds = states[:, : spec.n].reshape(64, spec.rounds, steps)
    ends = states[:, 1:].reshape(64, spec.rounds, steps)
    expected = torch.stack(
        [log_T[rounds, code[v][rounds, torch.arange(steps)], ends].sum(-1) for v in range(8)], -1
    )
    torch.testing.assert_close(decoder.round_rows(states)[..., :8], expected)
    keyed = Decoder(spec, StateFeatures("onehot", S, 3, None), decoder_input="start_pairs")
    start = states[:, : spec.n : steps].repeat_interleave(steps, 1)  # s_tau at every step
    key = ((t * S + start) * S + states[:, :-1]) * S + states[:, 1:]
    one_hot = torch.nn.functional.one_hot(key, steps * S**3).float()
    linear = (one_hot @ keyed.embed.weight).reshape(64, spec.rounds, steps, -1).sum(2)
    torch.testing.assert_close(keyed.round_rows(states), linear)


@pytest.mark.parametrize("mu, decoder_d, width", [(3, None, 32), (6, None, 128), (6, 48, 48)])
def test_the_decoder_is_wide_enough_for_the_scores_of_a_round_s_values(mu, decoder_d, width):
    """model.net.decoder_d null: d, or 2^(mu + 1) where that is wider (a round's row holds the
    scores of its 2^mu values; d = 32 holds 8 at mu = 3, not 64 at mu = 6); the encoder keeps
    d."""
    config = compose_config(
        f"code.mu={mu}", "code.rate=1/4", f"model.net.decoder_d={decoder_d or 'null'}"
    )
    problem = problem_from_config({"name": "lucky_wheel"}, config.code)
    encoder, decoder, _ = networks(problem, config.model.net)
    assert decoder.head.in_features == width
    assert encoder.head.in_features == 32


@pytest.mark.parametrize("n_actions", [2, 3, 5, 6, 20, 40])
def test_the_fit_teaches_each_action_well_inside_its_bin(n_actions):
    """x / (|X| - 1) up to 5 actions (the paper's MDPs: their fits unchanged); beyond, every
    interior target at least a quarter bin from its bin's edges, and each quantizes to x."""
    from act2comm.coder.quantizer import quantize
    from act2comm.coder.warm_start import fit_targets

    x = torch.arange(n_actions, dtype=torch.float32)
    taught = fit_targets(torch.arange(n_actions), n_actions)
    assert torch.equal(quantize(torch.logit(taught.double()), n_actions), x.long())
    if n_actions <= 5:
        assert torch.equal(taught, x / (n_actions - 1))
    place = (n_actions * taught - x)[1:-1]  # where in its bin, 0 .. 1
    assert bool(((place >= 0.25 - 1e-6) & (place <= 0.75 + 1e-6)).all())
