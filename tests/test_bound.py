"""The model-based encoder objectives: the union-Bhattacharyya bound and its greedy search
(act2comm/coder/bound.py)."""

import itertools

import pytest
import torch

from act2comm.channel import EASChannel
from act2comm.coder.bound import (
    bit_fractions,
    flip_gains,
    hard_bound,
    reward_gains,
    round_codebooks,
)
from act2comm.coder.encoder import Encoder
from act2comm.coder.layers import StateFeatures
from act2comm.coder.objective import encoder_objective, greedy_flips
from act2comm.coder.quantizer import quantize
from act2comm.coder.spec import CodeSpec
from act2comm.coder.system import message_blocks, transmit
from act2comm.config import ModelConfig, set_key, validate
from act2comm.envs import make_env
from act2comm.errors import ConfigError
from act2comm.training.module import optimizer_steps


def _T(mdp) -> torch.Tensor:
    return torch.tensor(mdp.T, dtype=torch.float64)


def test_on_the_wheel_the_bound_weighs_erasure_to_the_distance_by_the_bits():
    """Every wheel state is a BEC(0.2): B(v, w) = 0.2^d for rules that ignore the state."""
    torch.manual_seed(0)
    codewords = torch.randint(0, 2, (4, 5))
    U = codewords[None, :, None, :].expand(1, 4, 3, 5)  # the same bit in every state
    h = bit_fractions(2).double()
    d = (codewords[:, None] != codewords[None]).sum(-1)
    expected = float((h * 0.2 ** d.double()).sum() / 4)
    assert float(
        hard_bound(U, _T(make_env("lucky_wheel")), torch.zeros(1, dtype=torch.long), h)
    ) == pytest.approx(expected)


def test_the_bound_sums_over_every_path():
    torch.manual_seed(1)
    mdp = make_env("lucky_wheel")
    T = _T(mdp)
    U = torch.randint(0, 2, (1, 2, 3, 4))  # two values (mu = 1), state-dependent rules
    brute = 0.0
    for path in itertools.product(range(3), repeat=4):
        s, term = 2, 1.0
        for t, s_next in enumerate(path):
            p_v = T[s, U[0, 0, s, t], s_next]
            p_w = T[s, U[0, 1, s, t], s_next]
            term *= float((p_v * p_w).sqrt())
            s = s_next
        brute += term
    h = bit_fractions(1).double()  # h(0, 1) = 1: J = (B(0,1) + B(1,0)) / 2
    assert float(hard_bound(U, T, torch.tensor([2]), h)) == pytest.approx(brute)


@pytest.mark.parametrize("env", ["lucky_wheel", "erratic_robot"])
def test_flip_gains_are_the_exact_changes_of_the_bound(env):
    torch.manual_seed(2)
    mdp = make_env(env)
    T, S, X = _T(mdp), mdp.n_states, mdp.n_actions
    U = torch.randint(0, X, (2, 4, S, 3))
    s0, h = torch.randint(0, S, (2,)), bit_fractions(2).double()
    J, gains = flip_gains(U, T, s0, h)
    assert torch.equal(J, hard_bound(U, T, s0, h))
    for n, v, s, t, x in itertools.product(range(2), range(4), range(S), range(3), range(X)):
        changed = U.clone()
        changed[n, v, s, t] = x
        assert float(hard_bound(changed, T, s0, h)[n] - J[n]) == pytest.approx(
            float(gains[n, v, s, t, x]), abs=1e-12
        )


def test_greedy_flips_lower_the_bound_by_the_drop_they_report():
    torch.manual_seed(3)
    T, h = _T(make_env("lucky_wheel")), bit_fractions(3).double()
    U, s0 = torch.randint(0, 2, (5, 8, 3, 6)), torch.randint(0, 3, (5,))
    better, drop = greedy_flips(U, T, s0, h, flips=4)
    J0, J1 = hard_bound(U, T, s0, h), hard_bound(better, T, s0, h)
    torch.testing.assert_close(J0 - J1, drop)
    assert (drop > 0).all()
    assert ((better != U).flatten(1).sum(1) <= 4).all()


def _expected_round_reward(U, T, r, s0):
    """Brute force: the mean over values of E[sum_t r(s_t, u_v(s_t, t))] / n, by enumerating
    every state path of one codebook set U (V, S, n) from s0."""
    V, S, n = U.shape
    total = 0.0
    for v in range(V):
        for path in itertools.product(range(S), repeat=n):
            prob, gain, s = 1.0, 0.0, s0
            for t in range(n):
                x = int(U[v, s, t])
                gain += float(r[s, x])
                if t + 1 < n:
                    prob *= float(T[s, x, path[t + 1]])
                    s = path[t + 1]
            total += prob * gain if path[0] == 0 else 0.0
    return total / (V * n)


@pytest.mark.parametrize("env", ["lucky_wheel", "random_3x3"])
def test_reward_gains_are_the_exact_changes_of_the_round_reward(env):
    """The round's mean reward and every single-entry change of it, against enumeration of
    the state paths (path[0] is a dummy: the start state is s0)."""
    torch.manual_seed(5)
    if env == "lucky_wheel":
        mdp = make_env(env)
        T, r = _T(mdp), torch.tensor(mdp.r, dtype=torch.float64)
    else:  # dense transitions and rewards that depend on the action
        T = torch.distributions.Dirichlet(torch.ones(3)).sample((3, 3)).double()
        T = T / T.sum(-1, keepdim=True)
        r = torch.rand(3, 3, dtype=torch.float64)
    S, X = r.shape
    U, s0 = torch.randint(0, X, (2, 2, S, 3)), torch.randint(0, S, (2,))
    mean, gains = reward_gains(U, T, r, s0)
    for i in range(2):
        exact = _expected_round_reward(U[i], T, r, int(s0[i]))
        assert float(mean[i]) == pytest.approx(exact, abs=1e-12)
    for n, v, s, t, x in itertools.product(range(2), range(2), range(S), range(3), range(X)):
        changed = U[n].clone()
        changed[v, s, t] = x
        delta = _expected_round_reward(changed, T, r, int(s0[n])) - float(mean[n])
        assert float(gains[n, v, s, t, x]) == pytest.approx(delta, abs=1e-12)


def test_reward_weighted_flips_raise_the_reward_and_report_their_score():
    torch.manual_seed(6)
    mdp = make_env("lucky_wheel")
    T, h = _T(mdp), bit_fractions(3).double()
    r = torch.tensor(mdp.r, dtype=torch.float64)
    U, s0 = torch.randint(0, 2, (5, 8, 3, 6)), torch.randint(0, 3, (5,))
    plain, _ = greedy_flips(U, T, s0, h, flips=4)
    better, drop = greedy_flips(U, T, s0, h, flips=4, r=r, reward_weight=50.0)
    before, after = reward_gains(U, T, r, s0)[0], reward_gains(better, T, r, s0)[0]
    score = lambda V: hard_bound(V, T, s0, h) - 50.0 * reward_gains(V, T, r, s0)[0]  # noqa: E731
    torch.testing.assert_close(score(U) - score(better), drop)
    assert (after > before).all() and (drop > 0).all()
    assert (reward_gains(plain, T, r, s0)[0] < after).all()


def _wheel_round(feedback: bool):
    torch.manual_seed(4)
    spec = CodeSpec.create(6, 3, "1/3")
    mdp = make_env("lucky_wheel")
    encoder = Encoder(spec, 3, StateFeatures("onehot", 3, 2, None), feedback=feedback)
    bits = torch.randint(0, 2, (16, 6))
    message = message_blocks(bits, spec)
    sent = transmit(
        encoder,
        EASChannel(mdp),
        message,
        torch.zeros(16, dtype=torch.long),
        torch.Generator().manual_seed(5),
    )
    return spec, mdp, encoder, bits, message, sent


def test_round_codebooks_hold_the_sent_code_at_the_true_value():
    spec, _, encoder, bits, message, sent = _wheel_round(feedback=True)
    steps, rows = spec.steps_per_round, torch.arange(16)
    values = (bits.reshape(16, 2, 3) * torch.tensor([4, 2, 1])).sum(-1)
    for tau in range(spec.rounds):
        z = round_codebooks(encoder, message, sent.feedback, tau)
        assert z.shape == (16, 8, 3, steps)
        torch.testing.assert_close(
            z[rows, values[:, tau]],
            sent.Z[:, :, tau * steps : (tau + 1) * steps],
            atol=1e-5,
            rtol=0,
        )


@pytest.mark.parametrize("mode", ["bound", "search"])
def test_the_objective_is_the_hard_bound_and_reaches_the_encoder(mode):
    spec, mdp, encoder, _, message, sent = _wheel_round(feedback=False)
    T = torch.tensor(mdp.T, dtype=torch.float32)
    loss, J = encoder_objective(encoder, T, message, None, sent.states, mode, 5.0, 2)
    h, steps = bit_fractions(3), spec.steps_per_round
    hard = [
        hard_bound(
            quantize(round_codebooks(encoder, message, None, tau), 2),
            T,
            sent.states[:, tau * steps],
            h,
        ).mean()
        for tau in range(spec.rounds)
    ]
    assert float(J) == pytest.approx(float(sum(hard) / len(hard)), rel=1e-5)
    if mode == "bound":
        assert loss.item() == pytest.approx(float(J), rel=1e-5)
    else:  # the flip term is a cross-entropy weighted by positive drops
        assert loss.item() > float(J)
    loss.backward()
    grads = [p.grad for p in encoder.parameters() if p.grad is not None]
    assert grads and all(torch.isfinite(g).all() for g in grads)
    assert sum(float(g.abs().sum()) for g in grads) > 0


def test_search_messages_scores_the_first_messages_only():
    spec, mdp, encoder, _, message, sent = _wheel_round(feedback=True)
    T, r = torch.tensor(mdp.T, dtype=torch.float32), torch.tensor(mdp.r, dtype=torch.float32)
    few = encoder_objective(
        encoder, T, message, sent.feedback, sent.states, "search", 5.0, 2, 1.0, r, 3.0, 4
    )
    sliced = encoder_objective(
        encoder,
        T,
        message[:4],
        sent.feedback[:4],
        sent.states[:4],
        "search",
        5.0,
        2,
        1.0,
        r,
        3.0,
    )
    assert few[0].item() == pytest.approx(sliced[0].item(), rel=1e-6)
    assert float(few[1]) == pytest.approx(float(sliced[1]), rel=1e-6)


def test_search_rounds_scores_a_window_of_rounds_that_moves_through_them_all():
    """``model.search.rounds``: the loss and J over the window are the means of those rounds'
    own terms (each round scored alone), and the windows of consecutive iterations cover
    every round in turn."""
    from act2comm.training.strategies import scored_rounds

    assert scored_rounds(None, 32, 5) is None and scored_rounds(4, 4, 5) is None
    assert scored_rounds(4, 32, 7) == [28, 29, 30, 31] and scored_rounds(4, 32, 8) == [0, 1, 2, 3]
    assert sorted(sum((scored_rounds(3, 8, i) for i in range(8)), [])) == sorted(list(range(8)) * 3)
    spec, mdp, encoder, _, message, sent = _wheel_round(feedback=True)
    T, r = torch.tensor(mdp.T, dtype=torch.float32), torch.tensor(mdp.r, dtype=torch.float32)

    def objective(rounds):
        args = (encoder, T, message, sent.feedback, sent.states, "search", 5.0, 2, 1.0, r, 3.0)
        return encoder_objective(*args, rounds=rounds)

    every, none = objective([0, 1]), objective(None)  # k = 6, mu = 3: two rounds
    assert every[0].item() == pytest.approx(none[0].item(), rel=1e-6)
    alone = [objective([tau]) for tau in (0, 1)]
    pair = objective([1, 0])
    assert alone[0][0].item() != pytest.approx(alone[1][0].item(), rel=1e-3)
    assert pair[0].item() == pytest.approx(sum(a[0].item() for a in alone) / 2, rel=1e-5)
    assert float(pair[1]) == pytest.approx(sum(float(a[1]) for a in alone) / 2, rel=1e-5)


def test_a_random_round_code_is_drawn_from_the_policy_and_the_best_of_its_draws():
    from act2comm.coder.warm_start import codewords, random_round_code, simplex_code

    spec, mdp = CodeSpec.create(12, 3, "1/3"), make_env("lucky_wheel")
    T, h = _T(mdp), bit_fractions(3).double()
    deterministic = torch.tensor([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0]], dtype=torch.float64)
    code = random_round_code(spec, deterministic, T, 2, 0)
    assert code.shape == (4, 3, 8, 3, 9) and (code == code[:, :1]).all()  # the same every start
    code = code[:, 0]
    assert (code[:, :, 0] == 0).all() and (code[:, :, 1] == 1).all() and (code[:, :, 2] == 0).all()
    pi = torch.tensor([[0.7, 0.3], [0.3, 0.7], [0.5, 0.5]], dtype=torch.float64)
    starts = torch.arange(3)

    def J(c):
        return sum(
            float(hard_bound(round_.expand(3, -1, -1, -1), T, starts, h).mean()) for round_ in c
        )

    first = random_round_code(spec, pi, T, 1, 7)[:, 0]
    best = random_round_code(spec, pi, T, 8, 7)[:, 0]
    assert J(best) <= J(first)
    many = torch.cat([random_round_code(spec, pi, T, 1, seed)[:, 0] for seed in range(20)])
    share = torch.stack([(many[:, :, s] == 1).double().mean() for s in range(3)])
    torch.testing.assert_close(share, pi[:, 1], atol=0.02, rtol=0)  # 17280 draws a state
    bits, starts = torch.randint(0, 2, (5, 12)), torch.randint(0, 3, (5, 4))
    per_start = torch.randint(0, 2, (4, 3, 8, 3, 9))
    rules = codewords(bits, starts, per_start, spec)  # (N, S, n): round tau's start and value
    values = (bits.reshape(5, 4, 3) * torch.tensor([4, 2, 1])).sum(-1)
    for tau in range(4):
        played = per_start[tau, starts[:, tau], values[:, tau]]
        assert torch.equal(rules[:, :, 9 * tau : 9 * (tau + 1)], played)
    assert torch.equal(simplex_code(spec, 3)[0, 1, 5, 1], simplex_code(spec, 3)[3, 2, 5, 2])


def _model(**settings) -> ModelConfig:
    """``model.*`` with ``settings`` (dotted within model: ``loss.encoder``), checked."""
    model: dict = {}
    for key, value in settings.items():
        set_key(model, key.replace("__", "."), value)
    return validate({"model": model}).model


def test_encoder_loss_config():
    assert optimizer_steps(_model(), 10) == 10 * 23  # s_in + 1 + 2
    assert optimizer_steps(_model(loss__encoder="search"), 10) == 10 * 3
    assert optimizer_steps(_model(optim__decoder_steps=5), 10) == 10 * 26
    search_then_decoder = _model(loss__encoder="search", tail__encoder_iterations=6)
    assert optimizer_steps(search_then_decoder, 10) == 6 * 3 + 4 * 2
    bad_values = (
        ("loss.encoder", "exact"),
        ("loss.bound_gamma", 0.0),
        ("search.flips", 0),
        ("search.weight", -1.0),
        ("optim.decoder_steps", 0),
        ("tail.encoder_iterations", -1),
        ("init.code", "hamming"),
        ("init.steps", 0),
        ("init.by_start", True),
    )
    for key, bad in bad_values:
        with pytest.raises(ConfigError, match=f"model.{key}"):
            _model(**{key.replace(".", "__"): bad})


def _expanded_chain_reward(code, mdp):
    """The long-run reward per step of the round code (V, S, n), or code per start state
    (S_start, V, S, n), played back to back with uniform values, from the Markov chain on
    (round's start, value, step, state) and its Cesaro limit from (s_0, any value, step 0,
    s_0): independent of coder/bound.py's recursions."""
    from act2comm.mdp import cesaro_limit

    per_start = code.dim() == 4
    code = code if per_start else code[None]
    A, V, S, n = code.shape
    index = lambda a, v, t, s: ((a * V + v) * n + t) * S + s  # noqa: E731
    size = A * V * n * S
    P, gain = torch.zeros(size, size, dtype=torch.float64), torch.zeros(size)
    for a, v, t, s in itertools.product(range(A), range(V), range(n), range(S)):
        x = int(code[a, v, s, t])
        gain[index(a, v, t, s)] = float(mdp.r[s, x])
        for s2 in range(S):
            if t + 1 < n:
                P[index(a, v, t, s), index(a, v, t + 1, s2)] = float(mdp.T[s, x, s2])
            else:
                for w in range(V):
                    P[index(a, v, t, s), index(s2 if per_start else 0, w, 0, s2)] = (
                        float(mdp.T[s, x, s2]) / V
                    )
    s0 = mdp.initial_state
    start = index(s0 if per_start else 0, 0, 0, s0)
    return float(torch.as_tensor(cesaro_limit(P.numpy(), start)) @ gain.double())


def test_a_round_codes_long_run_reward_is_that_of_its_chain_over_value_step_and_state():
    from act2comm.coder.warm_start import code_value, round_start

    mdp = make_env("catch_ball", p=0.2)
    T, r = _T(mdp), torch.tensor(mdp.r)
    gen = torch.Generator().manual_seed(3)
    code = torch.randint(0, 3, (2, mdp.n_states, 3), generator=gen)
    J, reward = code_value(code, T, r, mdp.initial_state)
    assert reward == pytest.approx(_expanded_chain_reward(code, mdp), abs=1e-9)
    w = round_start(code, T, mdp.initial_state)
    assert float(w.sum()) == pytest.approx(1.0) and (w >= 0).all()
    h = bit_fractions(1).double()
    per_start = hard_bound(code.expand(mdp.n_states, -1, -1, -1), T, torch.arange(27), h)
    assert J == pytest.approx(float(w @ per_start), rel=1e-9)  # J is linear in the start


def test_the_searched_round_code_meets_its_level_below_the_bound_of_its_draw():
    from act2comm.coder.target import target_policy
    from act2comm.coder.warm_start import code_value, search_from_draws, searched_round_code

    mdp, spec = make_env("lucky_wheel"), CodeSpec.create(12, 3, "1/5")
    T, r, s0 = _T(mdp), torch.tensor(mdp.r), mdp.initial_state
    pi = torch.tensor(target_policy(mdp, "capacity", 2.0))
    drawn = search_from_draws(spec, pi, T, r, 2.0, 4, 0, s0, 5)  # no flips: the draw
    searched = search_from_draws(spec, pi, T, r, 2.0, 4, 3000, s0, 5)
    (J0, _), (J1, reward) = code_value(drawn, T, r, s0), code_value(searched, T, r, s0)
    assert reward >= 2.0 and J1 < 0.8 * J0
    assert reward == pytest.approx(_expanded_chain_reward(searched, mdp), abs=1e-9)
    free = code_value(search_from_draws(spec, pi, T, r, -float("inf"), 4, 3000, s0, 5), T, r, s0)
    assert free[0] < J1 and free[1] < 2.0  # without the level the search spends the reward
    best = searched_round_code(spec, pi, T, r, 2.0, 4, 3000, 3, s0, 4)
    assert best.shape == (4, 3, 8, 3, 15) and (best == best[0, 0]).all()
    singles = [
        code_value(search_from_draws(spec, pi, T, r, 2.0, 4, 3000, s0, 4 + i), T, r, s0)
        for i in range(3)
    ]
    assert code_value(best[0, 0], T, r, s0)[0] == pytest.approx(min(J for J, _ in singles))


def test_a_code_per_start_state_is_scored_exactly_and_searched_below_its_round_code():
    """start_state_code: its long-run reward is that of the chain that remembers the round's
    start, its J is the start-weighted J of each start's own code, and its search from the
    round code keeps the level and lowers J; with every start's code equal it is the round
    code's value."""
    from act2comm.coder.target import target_policy
    from act2comm.coder.warm_start import (
        code_value,
        round_start,
        search_from_draws,
        start_state_code,
    )

    mdp, spec = make_env("lucky_wheel"), CodeSpec.create(12, 3, "1/4")
    T, r, s0 = _T(mdp), torch.tensor(mdp.r), mdp.initial_state
    pi = torch.tensor(target_policy(mdp, "capacity", 1.8))
    round_code = search_from_draws(spec, pi, T, r, 1.8, 4, 3000, s0, 1)
    tied = round_code[None].expand(3, -1, -1, -1)
    assert code_value(tied, T, r, s0) == pytest.approx(code_value(round_code, T, r, s0), rel=1e-9)
    code = start_state_code(round_code, T, r, 1.8, 3000, s0)
    (J0, _), (J1, reward) = code_value(round_code, T, r, s0), code_value(code, T, r, s0)
    assert code.shape == (3, 8, 3, 12) and not (code == code[:1]).all()
    assert reward >= 1.8 and J1 < 0.9 * J0
    assert reward == pytest.approx(_expanded_chain_reward(code, mdp), abs=1e-9)
    w, h = round_start(code, T, s0), bit_fractions(3).double()
    own = torch.stack([hard_bound(code[a : a + 1], T, torch.tensor([a]), h)[0] for a in range(3)])
    assert J1 == pytest.approx(float(w @ own), rel=1e-9)
