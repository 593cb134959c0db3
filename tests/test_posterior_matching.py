"""Reward-constrained posterior matching: exact Bayes, pi-matched actions, error-free decoding
well below capacity."""

import numpy as np
import pytest
import torch

from act2comm.coder.spec import CodeSpec
from act2comm.envs import make_env
from act2comm.errors import Act2CommError
from act2comm.evaluation.evaluate import evaluate
from act2comm.schemes.posterior_matching import PosteriorMatching
from act2comm.theory import capacity


def _send(scheme, batch, seed=0):
    gen = torch.Generator().manual_seed(seed)
    bits = torch.randint(0, 2, (batch, scheme.spec.k), generator=gen)
    slots = torch.full((batch,), scheme.mdp.initial_state, dtype=torch.long)
    return bits, scheme.transmit(bits, slots, gen)


@pytest.mark.parametrize("order", ["posterior", "index"])
def test_the_posterior_is_exact_bayes(order):
    """Brute force on k = 6: every message's likelihood is the product of T along the
    states, each action being that message's group at that step given the shared uniforms;
    the receiver's recomputation from the states alone agrees with the transmitter's copy."""
    mdp = make_env("catch_ball", p=0.2)
    spec = CodeSpec.create(6, 3, "1/2")
    pm = PosteriorMatching(mdp, spec, capacity(mdp, 0.8).policy, seed=1, order=order)
    bits, sent = _send(pm, 8)
    states, u, post = pm._last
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
    with pytest.raises(Act2CommError, match="k = 21 > 20"):
        PosteriorMatching(mdp, CodeSpec.create(21, 3, "1/2"), np.full((3, 2), 0.5), 0)
    pm = PosteriorMatching(mdp, CodeSpec.create(18, 3, "1/2"), np.full((3, 2), 0.5), 0)
    with pytest.raises(Act2CommError, match="use batch_size <= 256$"):
        _send(pm, 1024)
    with pytest.raises(Act2CommError, match="order must be one of"):
        PosteriorMatching(mdp, CodeSpec.create(6, 3, "1/2"), np.full((3, 2), 0.5), 0, "random")
