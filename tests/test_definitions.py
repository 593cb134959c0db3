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
    encoder_objective,
    greedy_flips,
    hard_bound,
    round_codebooks,
)
from act2comm.coder.build import networks, problem_from_config
from act2comm.coder.quantizer import quantize
from act2comm.coder.spec import CodeSpec
from act2comm.coder.system import message_blocks
from act2comm.coder.warm_start import fit_to_code, random_round_code, simplex_code
from act2comm.envs import make_env, random_mdp
from act2comm.mdp import TabularMDP
from act2comm.schemes.posterior_matching import PosteriorMatching
from act2comm.training.run import compose_config

# --- the search objective ------------------------------------------------------------------


def _markov_coder(*overrides: str):
    """A small Markov coder on the wheel (one round of 3 bits in 6 steps), its problem, and
    4 messages with their start states."""
    config = compose_config("code.k=3", "code.rate=1/2", "model.net.feedback=false", *overrides)
    problem = problem_from_config({"name": "lucky_wheel"}, config.code)
    torch.manual_seed(3)
    encoder = networks(problem, config.model.net)[0]
    bits = torch.tensor([[0, 0, 0], [1, 0, 1], [0, 1, 1], [1, 1, 0]])
    states = torch.zeros(4, problem.spec.n + 1, dtype=torch.long)
    states[:, 0] = torch.tensor([0, 1, 2, 0])
    T = torch.tensor(problem.mdp.T, dtype=torch.float32)
    return encoder, problem, message_blocks(bits, problem.spec), states, T


def test_the_search_objective_s_flip_and_anchor_terms_are_their_formulas():
    """loss = J + w mean_n(drop_n sum over the flipped entries of CE(sigmoid z, (x' + 1/2) /
    |X|)) + a CE(sigmoid z, x' / (|X| - 1)) over every entry, x' the flipped code's action:
    each term, on top of J, against its formula from the same greedy flips."""
    encoder, problem, message, states, T = _markov_coder()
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


# --- the burn-in ---------------------------------------------------------------------------


def _cycle(length: int) -> TabularMDP:
    """A periodic chain: every action moves s -> s + 1 (mod length)."""
    T = np.zeros((length, 2, length))
    for s in range(length):
        T[s, :, (s + 1) % length] = 1.0
    return TabularMDP(T, np.zeros((length, 2)), name=f"cycle{length}")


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
    ],
)
def test_the_burn_in_is_the_first_message_count_within_tolerance(env, n, tol):
    """m = burn_in_messages: after m messages of n steps the lazy chain is within tol of the
    long-run distribution and after m - 1 it is not (or m is the floor of one message); the
    periodic cycle's own chain never converges, its lazy chain does."""
    mdp = make_env("lucky_wheel") if env == "wheel" else _cycle(3)
    pi = np.full((mdp.n_states, mdp.n_actions), 1 / mdp.n_actions)
    if env == "wheel":
        pi = np.array([[0.9, 0.1], [0.3, 0.7], [0.6, 0.4]])
    m = mdp.burn_in_messages(pi, n, tol)
    assert _distance(mdp, pi, m * n) <= tol
    assert m == 1 or _distance(mdp, pi, (m - 1) * n) > tol
    assert m < 100 * mdp.n_states  # the lazy chain converged: the step limit was not reached


# --- posterior matching ---------------------------------------------------------------------


def _matching(cls=PosteriorMatching, mdp=None, seed=1):
    mdp = mdp if mdp is not None else make_env("catch_ball", p=0.2)
    pi = np.full((mdp.n_states, mdp.n_actions), 1 / mdp.n_actions)
    return cls(mdp, CodeSpec.create(6, 3, "1/2"), pi, seed=seed)


def _send(scheme, batch: int, seed: int = 0):
    gen = torch.Generator().manual_seed(seed)
    bits = torch.randint(0, 2, (batch, scheme.spec.k), generator=gen)
    slots = torch.full((batch,), scheme.mdp.initial_state, dtype=torch.long)
    return bits, scheme.transmit(bits, slots, gen)


def test_the_receiver_recomputes_the_posterior_for_states_it_was_not_sent():
    """The receiver reuses the transmitter's posterior only for the states just sent: given
    other states of the same shape (another transmission with the same shared uniforms and
    other bits and noise) it decodes from their own posterior."""
    pm, twin = _matching(seed=1), _matching(seed=1)
    _send(pm, 16, seed=0)
    _send(twin, 16, seed=5)
    states, u, post = pm._last
    other, u_twin, post_twin = twin._last
    assert torch.equal(u, u_twin) and not torch.equal(other, states)
    assert not torch.equal(post_twin, post)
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
