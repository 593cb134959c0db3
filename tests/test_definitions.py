"""Each piece of the code search, the warm start, the burn-in and posterior matching against
its definition, computed here independently: the search objective's anchor and flip terms,
the best-of-draws selection, the warm start's learning rate, the burn-in's length, the
receiver's cached posterior and the compiled Bayes step."""

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from act2comm.coder.bound import (
    bit_fractions,
    flip_gains,
    hard_bound,
    reward_gains,
    round_codebooks,
)
from act2comm.coder.build import networks, problem_from_config
from act2comm.coder.objective import encoder_objective, greedy_flips
from act2comm.coder.quantizer import quantize
from act2comm.coder.spec import CodeSpec
from act2comm.coder.system import message_blocks
from act2comm.coder.target import target_policy
from act2comm.coder.warm_start import (
    code_value,
    every_round,
    fit_to_code,
    greedy_search,
    random_round_code,
    search_from_draws,
    searched_round_code,
    simplex_code,
    start_state_code,
)
from act2comm.envs import make_env, random_mdp
from act2comm.mdp import TabularMDP
from act2comm.schemes.posterior_matching import PosteriorMatching
from act2comm.training.run import compose_config

# --- the search objective ------------------------------------------------------------------


WHEEL, THREE_ACTIONS = {"name": "lucky_wheel"}, {"name": "random", "n_states": 3, "n_actions": 3}


def _markov_coder(*overrides: str, env: dict = WHEEL):
    """A small Markov coder on the wheel, or another MDP of 3 states (one round of 3 bits in
    6 steps), its problem, and 4 messages with their start states."""
    config = compose_config("code.k=3", "code.rate=1/2", "model.net.feedback=false", *overrides)
    problem = problem_from_config(env, config.code)
    torch.manual_seed(3)
    encoder = networks(problem, config.model.net)[0]
    bits = torch.tensor([[0, 0, 0], [1, 0, 1], [0, 1, 1], [1, 1, 0]])
    states = torch.zeros(4, problem.spec.n + 1, dtype=torch.long)
    states[:, 0] = torch.tensor([0, 1, 2, 0])
    T = torch.tensor(problem.mdp.T, dtype=torch.float32)
    return encoder, problem, message_blocks(bits, problem.spec), states, T


@pytest.mark.parametrize("env", [WHEEL, THREE_ACTIONS], ids=["wheel", "three_actions"])
def test_the_search_objective_s_flip_and_anchor_terms_are_their_formulas(env):
    """loss = J + w mean_n(drop_n sum over the flipped entries of CE(sigmoid z, (x' + 1/2) /
    |X|)) + a CE(sigmoid z, x' / (|X| - 1)) over every entry, x' the flipped code's action:
    each term, on top of J, against its formula from the same greedy flips (with 2 and 3
    actions, where x' / (|X| - 1) and x' (|X| - 1) differ); scoring the first two messages is
    the objective of those two."""
    encoder, problem, message, states, T = _markov_coder(env=env)
    X, h = problem.mdp.n_actions, bit_fractions(problem.spec.mu)

    def objective(weight: float, anchor: float):
        kw = {"mode": "search", "gamma": 5.0, "flips": 2, "flip_weight": weight, "anchor": anchor}
        with torch.no_grad():
            return encoder_objective(encoder, T, message, None, states, **kw)

    with torch.no_grad():
        z = round_codebooks(encoder, message, None, 0)  # the only round
    U = quantize(z, X)
    better, drop = greedy_flips(U, T, states[:, 0], h, 2)
    changed = better != U
    assert changed.any() and (drop > 0).any()  # the flips move entries: the terms are not 0
    base, J = objective(0.0, 0.0)
    assert torch.allclose(base, J)  # without the terms the loss is the hard code's J
    ce_flip = F.binary_cross_entropy_with_logits(z, (better + 0.5) / X, reduction="none")
    flip = (drop * (ce_flip * changed).flatten(1).sum(1)).mean()
    assert torch.allclose(objective(2.0, 0.0)[0] - base, 2.0 * flip, rtol=1e-5)
    kept = F.binary_cross_entropy_with_logits(z, better / (X - 1))  # every entry
    assert torch.allclose(objective(0.0, 0.7)[0] - base, 0.7 * kept, rtol=1e-5)
    unmasked = (drop * ce_flip.flatten(1).sum(1)).mean()
    assert not torch.allclose(flip, unmasked)  # the mask matters on this code
    r = torch.tensor(problem.mdp.r, dtype=T.dtype)  # with a reward weight, its flips
    rewarded, drop_r = greedy_flips(U, T, states[:, 0], h, 2, r, 0.5)
    assert not torch.equal(rewarded, better)  # the reward moves the flips here
    ce_r = F.binary_cross_entropy_with_logits(z, (rewarded + 0.5) / X, reduction="none")
    flip_r = (drop_r * (ce_r * (rewarded != U)).flatten(1).sum(1)).mean()
    kw = {"mode": "search", "gamma": 5.0, "flips": 2, "flip_weight": 2.0}
    with torch.no_grad():
        weighted = encoder_objective(
            encoder, T, message, None, states, r=r, reward_weight=0.5, **kw
        )
    assert torch.allclose(weighted[0] - base, 2.0 * flip_r, rtol=1e-5)
    kw = {"mode": "search", "gamma": 5.0, "flips": 2, "flip_weight": 2.0, "anchor": 0.7}
    with torch.no_grad():
        first = encoder_objective(encoder, T, message, None, states, messages=2, **kw)
        two = encoder_objective(encoder, T, message[:2], None, states[:2], **kw)
    assert torch.equal(first[0], two[0]) and torch.equal(first[1], two[1])


def test_greedy_flips_run_until_no_flip_lowers_the_score_and_report_its_drop():
    """Given flips to spare, every codebook is flipped until no single change lowers
    J - w reward (each row stops on its own); the drop each reports is its score's exact
    change; a reward weight of 0.5 counts (it moves the search off the J-only one)."""
    encoder, problem, message, states, T = _markov_coder(env=THREE_ACTIONS)
    T, r, s0 = T.double(), torch.tensor(problem.mdp.r), states[:, 0]
    h = bit_fractions(problem.spec.mu).double()
    with torch.no_grad():
        U = quantize(round_codebooks(encoder, message, None, 0), 3)

    def score(code, weight):
        return hard_bound(code, T, s0, h) - weight * reward_gains(code, T, r, s0)[0]

    found = {}
    for weight in (0.0, 0.5):
        better, drop = greedy_flips(U, T, s0, h, 10**4, r, weight)
        gains = flip_gains(better, T, s0, h)[1] - weight * reward_gains(better, T, r, s0)[1]
        assert (gains.flatten(1).min(1).values >= -1e-12).all()  # no flip lowers it further
        assert torch.allclose(drop, score(U, weight) - score(better, weight), atol=1e-9)
        found[weight] = better
    flipped = (found[0.0] != U).flatten(1).sum(1)
    assert flipped.min() < flipped.max()  # the rows stopped after different numbers of flips
    assert not torch.equal(found[0.0], found[0.5])


def test_the_random_round_code_is_the_argmin_of_its_own_draws():
    """The code fitted is the draw of lowest J among the same draws (their generator replayed
    here), which on this seed is not the first one."""
    mdp, spec = make_env("catch_ball", p=0.2), CodeSpec.create(3, 3, "1/2")
    pi = torch.full((mdp.n_states, mdp.n_actions), 1 / mdp.n_actions, dtype=torch.float64)
    T = torch.tensor(mdp.T, dtype=torch.float64)
    chosen = random_round_code(spec, pi, T, draws=6, seed=4)
    gen, S, V, n = torch.Generator().manual_seed(4), mdp.n_states, 2**spec.mu, 2 * spec.mu
    rows = pi[None, :, None].expand(V, S, n, -1).reshape(-1, mdp.n_actions)
    h, starts, draws, bounds = bit_fractions(spec.mu).double(), torch.arange(S), [], []
    for _ in range(6):
        code = torch.multinomial(rows, spec.rounds, replacement=True, generator=gen)
        draws.append(code.T.reshape(spec.rounds, V, S, n))
        J = [hard_bound(c.expand(S, -1, -1, -1), T, starts, h).mean() for c in draws[-1]]
        bounds.append(float(sum(J)))
    best = int(np.argmin(bounds))
    assert best > 0 and bounds[best] < bounds[0]
    assert torch.equal(chosen, draws[best][:, None].expand(-1, S, -1, -1, -1))


def test_the_search_starts_from_the_draw_of_least_j_plus_ten_times_the_reward_shortfall():
    """Of the draws (their generator replayed here), the search starts from the one of least
    J + 10 max(0, floor - reward): at this floor neither the draw of least J nor that of least
    shortfall."""
    mdp, spec = make_env("lucky_wheel"), CodeSpec.create(6, 3, "1/2")
    T, r, s0 = torch.tensor(mdp.T), torch.tensor(mdp.r), mdp.initial_state
    pi = torch.tensor(target_policy(mdp, "capacity", 1.5))
    floor, gen = 1.55, torch.Generator().manual_seed(0)
    rows = pi.double()[None, :, None].expand(8, 3, 6, 2).reshape(-1, 2)
    drawn = [torch.multinomial(rows, 1, generator=gen).reshape(8, 3, 6) for _ in range(8)]
    J, reward = np.array([code_value(code, T, r, s0) for code in drawn]).T
    shortfall = np.maximum(0.0, floor - reward)
    best = int(np.argmin(J + 10.0 * shortfall))
    assert best != int(np.argmin(J)) and best != int(np.argmin(shortfall - 1e-3 * J))
    start = search_from_draws(spec, pi, T, r, floor, 8, 0, s0, 0)  # no flips: the start
    assert torch.equal(start, drawn[best])


def test_the_greedy_search_makes_as_many_flips_as_it_is_given_while_each_lowers_j():
    """From a draw where every greedy flip lowers J, ``flips = m`` changes m entries, each run
    one flip further than the last, and a flip more is one more greedy step from there."""
    mdp, spec = make_env("lucky_wheel"), CodeSpec.create(6, 3, "1/2")
    T, r, s0 = torch.tensor(mdp.T), torch.tensor(mdp.r), mdp.initial_state
    pi = torch.tensor(target_policy(mdp, "capacity", 1.5))
    start = search_from_draws(spec, pi, T, r, -float("inf"), 1, 0, s0, 0)
    path = [greedy_search(start, T, r, -float("inf"), m, s0) for m in range(5)]
    J = [code_value(code, T, r, s0)[0] for code in path]
    assert all(a > b for a, b in zip(J, J[1:], strict=False))
    assert [int((code != start).sum()) for code in path] == [0, 1, 2, 3, 4]
    for before, after in zip(path, path[1:], strict=False):
        assert torch.equal(greedy_search(before, T, r, -float("inf"), 1, s0), after)


def test_the_greedy_search_stops_after_patience_flips_without_a_new_best():
    """On this draw at the level 1.5 the best code is met after 5 flips, flips 6 to 10 find
    nothing better and flip 11 does: a patience of 5 stops with the code of flip 5, one of 6
    goes on to the best of the later run (reached at flip 15, none better by flip 21)."""
    mdp, spec = make_env("lucky_wheel"), CodeSpec.create(6, 3, "1/2")
    T, r, s0 = torch.tensor(mdp.T), torch.tensor(mdp.r), mdp.initial_state
    pi = torch.tensor(target_policy(mdp, "capacity", 1.5))
    start = search_from_draws(spec, pi, T, r, -float("inf"), 1, 0, s0, 0)

    def search(flips: int, patience: int = 10**6):
        return greedy_search(start, T, r, 1.5, flips, s0, patience=patience)

    after = {f: search(f) for f in (4, 5, 10, 11, 15, 21)}
    assert not torch.equal(after[4], after[5]) and torch.equal(after[5], after[10])
    assert not torch.equal(after[10], after[11]) and torch.equal(after[15], after[21])
    assert torch.equal(search(400, patience=5), after[5])
    assert torch.equal(search(400, patience=6), after[15])


def test_the_searched_code_is_its_best_restart_then_searched_per_start_state():
    """Without a level every restart searches J alone (a floor of -inf) and the lowest J is
    kept, here not the first restart's; ``by_start`` then searches that same code as one code
    per start state."""
    mdp, spec = make_env("lucky_wheel"), CodeSpec.create(6, 3, "1/2")
    T, r, s0 = torch.tensor(mdp.T), torch.tensor(mdp.r), mdp.initial_state
    pi = torch.tensor(target_policy(mdp, "capacity", 1.5))
    found = [search_from_draws(spec, pi, T, r, -float("inf"), 2, 30, s0, 7 + i) for i in range(3)]
    J = [code_value(code, T, r, s0)[0] for code in found]
    best = found[int(np.argmin(J))]
    assert min(J) < J[0]
    kw = {"level": None, "draws": 2, "flips": 30, "restarts": 3, "initial_state": s0, "seed": 7}
    searched = searched_round_code(spec, pi, T, r, **kw)
    assert torch.equal(searched, every_round(best, spec.rounds))
    per_start = start_state_code(best, T, r, -float("inf"), 30, s0)
    assert not (per_start == per_start[:1]).all()
    by_start = searched_round_code(spec, pi, T, r, by_start=True, **kw)
    assert torch.equal(by_start, every_round(per_start, spec.rounds))


def test_the_simplex_round_code_is_the_simplex_code_mod_2_in_every_round_start_and_state():
    """Value v's round codeword is bits(v) G mod 2, G the generator whose columns are every
    nonzero 3-bit column (the unit columns first), repeated to the round's 9 steps."""
    spec = CodeSpec.create(6, 3, "1/3")
    columns = [(4, 2, 1, 3, 5, 6, 7)[j % 7] for j in range(9)]  # most significant bit first
    G = np.array([[(c >> (2 - i)) & 1 for c in columns] for i in range(3)])
    values = np.array([[(v >> (2 - i)) & 1 for i in range(3)] for v in range(8)])
    words = torch.from_numpy(values @ G % 2)
    assert words.sum(1).max() >= 3  # a parity that differs mod 2 and mod 3
    code = simplex_code(spec, 4)
    assert code.shape == (2, 4, 8, 4, 9) and code.dtype == torch.long
    assert torch.equal(code, words[None, None, :, None].expand(2, 4, -1, 4, -1))


# --- the warm start's learning rate --------------------------------------------------------


def test_the_fit_runs_at_its_own_rate_and_leaves_the_optimizer_s_rate():
    """The recipe fits at 3e-3 with an encoder optimizer of 3e-5: one Adam step of the fit
    moves some weight by about the fit's rate (Adam's first step is lr sign(g)), not the
    optimizer's, and the optimizer keeps its own rate afterwards."""
    encoder, problem, *_ = _markov_coder()
    opt = torch.optim.Adam(encoder.parameters(), lr=3e-5)
    before = [p.detach().clone() for p in encoder.parameters()]
    code = simplex_code(problem.spec, problem.mdp.n_states)
    fit_to_code(encoder, problem.channel, code, steps=1, batch=32, seed=0, opt=opt, lr=3e-3)
    after = [p.detach() for p in encoder.parameters()]
    moved = max(float((p - q).abs().max()) for p, q in zip(after, before, strict=True))
    assert 1e-3 < moved <= 3e-3 * 1.001
    assert [g["lr"] for g in opt.param_groups] == [3e-5]


def test_the_fit_teaches_uniform_messages_from_every_start_state(monkeypatch):
    """Each of the fit's batches holds uniformly drawn messages (each bit 0 or 1 about half
    the time) sent from start states drawn over every state."""
    import act2comm.coder.warm_start as warm_start

    seen, codewords = [], warm_start.codewords
    monkeypatch.setattr(
        warm_start,
        "codewords",
        lambda bits, starts, *a: seen.append((bits, starts)) or codewords(bits, starts, *a),
    )
    _fitted(steps=2)
    for bits, starts in seen:  # two steps and the accuracy's batch
        assert 0.35 < bits.float().mean() < 0.65 and (bits.float().mean(0) < 1).all()
        assert set(starts[:, 0].tolist()) == {0, 1, 2}
    assert len(seen) == 3


def _fitted(steps: int, torch_seed: int = 0):
    """A feedback coder on a random MDP of 3 states and 3 actions fitted at its own rate to a
    random code of all three actions in two rounds, the second one a code per start state
    (so the targets depend on the fit's start states and rollouts): the coder and the fit's
    reported accuracy."""
    config = compose_config("code.k=6", "code.rate=1/2")
    problem = problem_from_config({"name": "random", "n_states": 3, "n_actions": 3}, config.code)
    torch.manual_seed(3)
    encoder = networks(problem, config.model.net)[0]
    code = torch.randint(0, 3, (2, 3, 8, 3, 6), generator=torch.Generator().manual_seed(1))
    code[0] = code[0, :1]  # round 1 the same from every start, round 2 a code per start
    opt = torch.optim.Adam(encoder.parameters(), lr=1e-5)
    torch.manual_seed(torch_seed)  # the fit draws from its own generator (seed 0), not torch's
    accuracy = fit_to_code(encoder, problem.channel, code, steps, 64, 0, opt, lr=3e-3)
    return encoder, accuracy


def test_the_fit_teaches_every_action_and_reports_its_accuracy():
    """Action x is taught as x / (|X| - 1): after 80 steps the encoder plays over 80% of the
    code's entries (the middle action included; a target of x (|X| - 1) or x / (|X| + 1)
    gets about two thirds or a third), against a third before the fit, and that is the
    accuracy it reports; the same seed fits the same weights whatever torch's global
    generator holds (the fit's messages, start states and rollouts are its own)."""
    _, untrained = _fitted(steps=0)
    _, accuracy = _fitted(steps=80)
    assert untrained < 0.6 and accuracy > 0.8
    again, _ = _fitted(steps=3, torch_seed=1)
    other, _ = _fitted(steps=3, torch_seed=2)
    for p, q in zip(again.parameters(), other.parameters(), strict=True):
        assert torch.equal(p, q)


# --- the burn-in ---------------------------------------------------------------------------


def _cycle(length: int) -> TabularMDP:
    """A periodic chain: every action moves s -> s + 1 (mod length)."""
    T = np.zeros((length, 2, length))
    for s in range(length):
        T[s, :, (s + 1) % length] = 1.0
    return TabularMDP(T, np.zeros((length, 2)), name=f"cycle{length}")


def _sticky() -> TabularMDP:
    """Two states that swap with probability 0.1 under either action: a slow chain."""
    T = np.zeros((2, 2, 2))
    T[0, :] = [0.9, 0.1]
    T[1, :] = [0.1, 0.9]
    return TabularMDP(T, np.zeros((2, 2)), name="sticky")


def _distance(mdp: TabularMDP, pi: np.ndarray, steps: int) -> float:
    """Total variation between the lazy chain (I + P) / 2 after ``steps`` from s_0 and the
    long-run state distribution."""
    P = mdp.chain(pi)
    lazy = 0.5 * (P + np.eye(len(P)))
    start = np.eye(len(P))[mdp.initial_state]
    return (
        0.5 * np.abs(start @ np.linalg.matrix_power(lazy, steps) - mdp.state_distribution(pi)).sum()
    )


@pytest.mark.parametrize(
    "env, n, tol",
    [
        ("wheel", 1, 1e-3),
        ("wheel", 4, 1e-3),
        ("wheel", 36, 1e-6),
        ("cycle", 1, 1e-3),
        ("cycle", 5, 1e-3),
        ("cycle", 7, 1e-9),
        ("sticky", 2, 1e-3),
        ("sticky", 20, 1e-3),
    ],
)
def test_the_burn_in_is_the_first_message_count_within_tolerance(env, n, tol):
    """m = burn_in_messages: after m messages of n steps the lazy chain is within tol of the
    long-run distribution and after m - 1 it is not (or m is the floor of one message); the
    periodic cycle's own chain never converges, its lazy chain does; the sticky chain takes
    about 60 steps, three messages of 20."""
    mdp = {"wheel": make_env("lucky_wheel"), "cycle": _cycle(3), "sticky": _sticky()}[env]
    pi = np.full((mdp.n_states, mdp.n_actions), 1 / mdp.n_actions)
    if env == "wheel":
        pi = np.array([[0.9, 0.1], [0.3, 0.7], [0.6, 0.4]])
    m = mdp.burn_in_messages(pi, n, tol)
    assert _distance(mdp, pi, m * n) <= tol
    assert m == 1 or _distance(mdp, pi, (m - 1) * n) > tol
    assert m < 100 * mdp.n_states  # the lazy chain converged: the step limit was not reached


# --- posterior matching ---------------------------------------------------------------------


def _matching(cls=PosteriorMatching, mdp=None, seed=1, form="table"):
    mdp = mdp if mdp is not None else make_env("catch_ball", p=0.2)
    pi = np.full((mdp.n_states, mdp.n_actions), 1 / mdp.n_actions)
    return cls(mdp, CodeSpec.create(6, 3, "1/2"), pi, seed=seed, form=form)


def _send(scheme, batch: int, seed: int = 0):
    gen = torch.Generator().manual_seed(seed)
    bits = torch.randint(0, 2, (batch, scheme.spec.k), generator=gen)
    slots = torch.full((batch,), scheme.mdp.initial_state, dtype=torch.long)
    return bits, scheme.transmit(bits, slots, gen)


@pytest.mark.parametrize("form", ["table", "intervals"])
def test_the_receiver_recomputes_the_posterior_for_states_it_was_not_sent(form):
    """The receiver reuses the transmitter's posterior only for the states just sent: given
    other states of the same shape (another transmission with the same shared uniforms and
    other bits and noise) it decodes from their own posterior, in either form."""
    pm, twin = _matching(seed=1, form=form), _matching(seed=1, form=form)
    _send(pm, 16, seed=0)
    _send(twin, 16, seed=5)
    states, u, post = pm._last
    other, u_twin, post_twin = twin._last
    assert torch.equal(u, u_twin) and not torch.equal(other, states)
    if form == "intervals":  # the classes, written out
        post, post_twin = post.table(6), post_twin.table(6)
        assert torch.equal(pm.received(other).table(6), post_twin)
        assert torch.equal(pm.received(states).table(6), post)
    assert not torch.equal(post_twin, post)
    if form == "table":
        assert torch.equal(pm.receiver.log_likelihood(other), torch.log(post_twin))
        assert torch.equal(pm.receiver.log_likelihood(states), torch.log(post))


def test_the_compiled_bayes_step_is_the_tensor_form_on_a_square_mdp():
    """As many states as actions, so that T[s, x, s'] and T[x, s, s'] both index: the compiled
    steps' posteriors, actions and rules are the tensor form's, to the last bit."""
    from act2comm.bench.reference import ReferencePosteriorMatching

    mdp = random_mdp(3, 3, seed=5)
    fast, reference = _matching(mdp=mdp), _matching(ReferencePosteriorMatching, mdp=mdp)
    (_, a), (_, b) = _send(fast, 32), _send(reference, 32)
    assert torch.equal(a.states, b.states) and torch.equal(a.actions, b.actions)
    assert torch.equal(a.U, b.U)
    assert torch.equal(fast._last[2], reference._last[2])
    assert torch.equal(fast.posterior(a.states, fast._last[1]), reference._last[2])
