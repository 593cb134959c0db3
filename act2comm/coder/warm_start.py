"""Start the encoder at a designed round code (``model.encoder_init``; ours, not in the paper).

The critic and the union-bound search both move a hard-quantized code by local steps, and from
a random start they settle in local optima of its sign pattern (README, "Why the critic's
wheel code stalls"). Instead the encoder is first fitted, before training, to play a round
code C[tau, v, s, t] -- the action of value v of block tau in state s at step t of round tau:

* ``simplex``: in every round and state row the codeword of the binary linear (mu / R, mu)
  code of :func:`act2comm.theory.erasure_codes.simplex_generator` (the nonzero mu-bit columns,
  cycled), the exhaustive optimum on the wheel's BEC(0.2) rounds at mu / R = 6 and 9;
* ``random_code``: entries drawn independently from the target policy pi(.|s) (pi*_V for
  ``code.target=capacity``), so the code earns V in expectation; of ``draws`` codes the one
  with the lowest union-Bhattacharyya bound (coder/bound.py) averaged over start states;
* ``random_code`` with ``model.init_search`` > 0: one round code for every round, drawn so,
  then improved by greedy entry flips on its exact bound and long-run reward
  (:func:`searched_round_code`).

The fit is a cross-entropy on the encoder's own rollouts (so it sees the feedback it will
see), with its own generator, stepped by the encoder's training optimizer; training then goes
on from the fitted encoder and the optimizer's state.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from act2comm.bits import all_values
from act2comm.channel import EASChannel
from act2comm.coder.bound import (
    bit_fractions,
    flip_gains,
    hard_bound,
    reward_gains,
    transition_kernels,
)
from act2comm.coder.encoder import Encoder, belief_map
from act2comm.coder.quantizer import quantize
from act2comm.coder.spec import CodeSpec
from act2comm.coder.system import block_labels, message_blocks, transmit
from act2comm.mdp import cesaro_limit
from act2comm.theory.erasure_codes import simplex_generator


def simplex_code(spec: CodeSpec, n_states: int) -> torch.Tensor:
    """The simplex round code in every round and state: (l, 2^mu, S, mu / R)."""
    G = torch.as_tensor(simplex_generator(spec.mu, spec.steps_per_round), dtype=torch.long)
    words = all_values(spec.mu) @ G % 2  # (2^mu, n_round)
    return words[None, :, None].expand(spec.rounds, -1, n_states, -1).clone()


def random_round_code(
    spec: CodeSpec, policy: torch.Tensor, T: torch.Tensor, draws: int, seed: int
) -> torch.Tensor:
    """Of ``draws`` codes with entries C[tau, v, s, t] ~ policy(.|s), the one whose rounds
    have the lowest union bound J, averaged over every start state: (l, 2^mu, S, mu / R)."""
    gen = torch.Generator().manual_seed(seed)
    (S, X), V, n = policy.shape, spec.n_symbols, spec.steps_per_round
    h, starts = bit_fractions(spec.mu).to(T.dtype), torch.arange(S)
    rows = policy.to(torch.float64)[None, :, None].expand(V, S, n, X).reshape(-1, X)
    best, best_J = None, float("inf")
    for _ in range(draws):
        picks = torch.multinomial(rows, spec.rounds, replacement=True, generator=gen)
        code = picks.T.reshape(spec.rounds, V, S, n)
        J = sum(float(hard_bound(c.expand(S, -1, -1, -1), T, starts, h).mean()) for c in code)
        if J < best_J:
            best, best_J = code, J
    return best


def round_start(code: torch.Tensor, T: torch.Tensor, initial_state: int) -> torch.Tensor:
    """The long-run distribution of a round's start state when the round code (V, S, n) is
    played back to back from ``initial_state`` with uniform values: the Cesaro limit of the
    round-to-round chain mean_v prod_t P_v(t), (S,) float64."""
    P = transition_kernels(F.one_hot(code, T.shape[1]).to(T.dtype)[None], T)[0]  # (V, n, S, S)
    M = P[:, 0]
    for t in range(1, P.shape[1]):
        M = M @ P[:, t]
    return torch.as_tensor(cesaro_limit(M.mean(0).numpy(), initial_state))


def code_value(code: torch.Tensor, T: torch.Tensor, r: torch.Tensor, initial_state: int):
    """(J, reward per step) of the round code (V, S, n) played back to back: the union bound
    and the exact long-run reward, both from the round-start distribution of
    :func:`round_start` (they are linear in it, coder/bound.py)."""
    w, h = round_start(code, T, initial_state)[None], bit_fractions(_mu(code)).to(T.dtype)
    return float(hard_bound(code[None], T, w, h)), float(reward_gains(code[None], T, r, w)[0])


def _mu(code: torch.Tensor) -> int:
    return code.shape[0].bit_length() - 1


def searched_round_code(
    spec: CodeSpec,
    policy: torch.Tensor,
    T: torch.Tensor,
    r: torch.Tensor,
    level: float | None,
    draws: int,
    flips: int,
    restarts: int,
    initial_state: int,
    seed: int,
) -> torch.Tensor:
    """One round code for every round (ours): the lowest J met that meets the reward ``level``
    (J alone for None) of ``restarts`` independent searches (:func:`search_from_draws`, seeds
    seed, seed + 1, ...); the local optima differ widely (on the Lucky Wheel at V = 2, R =
    1/5, 24 searches ended between J = 0.034 and 0.23). Returns (l, V, S, n)."""
    floor = -float("inf") if level is None else level
    found = []
    for i in range(restarts):
        code = search_from_draws(spec, policy, T, r, floor, draws, flips, initial_state, seed + i)
        J, reward = code_value(code, T, r, initial_state)
        found.append((reward < floor, J, i, code))
    return min(found)[3][None].expand(spec.rounds, -1, -1, -1).clone()


def search_from_draws(
    spec: CodeSpec,
    policy: torch.Tensor,
    T: torch.Tensor,
    r: torch.Tensor,
    floor: float,
    draws: int,
    flips: int,
    initial_state: int,
    seed: int,
    patience: int = 50,
) -> torch.Tensor:
    """Of ``draws`` round codes (V, S, n) with entries ~ policy(.|s), the one of lowest J +
    10 (shortfall of the long-run reward below ``floor``); then up to ``flips`` greedy
    single-entry changes, each the one that lowers J most among those that keep the reward at
    or above ``floor`` (while it is below: the one that raises it at the least cost in J), J
    and the reward changes exact at the current round-start distribution (coder/bound.py).
    Stops after ``patience`` flips without a new best (the start distribution moves with the
    code, so the greedy path can cycle); returns the best code met that meets ``floor``, else
    the draw."""
    gen = torch.Generator().manual_seed(seed)
    (S, X), V, n = policy.shape, spec.n_symbols, spec.steps_per_round
    h = bit_fractions(spec.mu).to(T.dtype)
    rows = policy.to(torch.float64)[None, :, None].expand(V, S, n, X).reshape(-1, X)

    def key(code):
        J, reward = code_value(code, T, r, initial_state)
        return J + 10.0 * max(0.0, floor - reward), J, reward

    drawn = [torch.multinomial(rows, 1, generator=gen).reshape(V, S, n) for _ in range(draws)]
    code = min((key(c) + (c,) for c in drawn), key=lambda d: d[0])[-1]
    best, best_J, stale = code, float("inf"), 0
    for done in range(flips + 1):
        w = round_start(code, T, initial_state)[None]
        J, dJ = flip_gains(code[None], T, w, h)  # the code's J and its changes (V, S, n, X)
        reward, dR = reward_gains(code[None], T, r, w)
        (J, reward), dJ, dR = (float(J), float(reward)), dJ[0], dR[0]
        if reward >= floor and J < best_J - 1e-12:
            best, best_J, stale = code, J, 0
        elif done > 0:
            stale += 1
            if stale >= patience:
                break
        if done == flips:
            break
        if reward >= floor:
            score = torch.where(reward + dR >= floor, dJ, torch.inf)
        else:
            score = torch.where(dR > 1e-12, dJ / dR, torch.inf)
        gain, where = score.flatten().min(0)
        if not torch.isfinite(gain) or (reward >= floor and gain >= -1e-12):
            break
        code = code.flatten().index_put((where // X,), where % X).reshape(V, S, n)
    return best


def codewords(bits: torch.Tensor, code: torch.Tensor, spec: CodeSpec) -> torch.Tensor:
    """The rules the round code sends for messages (N, k): (N, S, n), round tau's steps
    holding C[tau, value of block tau]."""
    labels = block_labels(bits, spec)  # (N, l)
    rows = code[torch.arange(spec.rounds), labels]  # (N, l, S, n_round)
    return rows.permute(0, 2, 1, 3).reshape(bits.shape[0], code.shape[2], -1)


def fit_to_code(
    encoder: Encoder,
    channel: EASChannel,
    code: torch.Tensor,
    steps: int,
    batch: int,
    seed: int,
    opt: torch.optim.Optimizer,
    lr: float,
) -> float:
    """Fit ``encoder`` to the round code (l, 2^mu, S, n_round) in every state row; returns the
    fraction of a fresh batch's codeword entries (all states) that quantize to the code's
    action. Action x is taught as sigmoid(z) -> x / (|X| - 1), inside the quantizer's bin of
    x (0 and 1 for binary actions). ``opt`` steps the encoder: the training's own optimizer,
    so training goes on with the fit's moments rather than a fresh Adam's. The fit runs at
    rate ``lr``; the optimizer's own rates are restored after it."""
    spec, gen = encoder.spec, torch.Generator().manual_seed(seed)
    rates = [group["lr"] for group in opt.param_groups]
    for group in opt.param_groups:
        group["lr"] = lr
    rounds, X = list(range(spec.rounds)), channel.n_actions

    def batch_of_targets():
        bits = torch.randint(0, 2, (batch, spec.k), generator=gen)
        s0 = torch.randint(0, channel.n_states, (batch,), generator=gen)
        message = message_blocks(bits, spec)
        feedback = transmit(encoder, channel, message, s0, gen).feedback  # its own rollouts
        return message, feedback, codewords(bits, code, spec)

    for _ in range(steps):
        message, feedback, target = batch_of_targets()
        Z = belief_map(encoder.beliefs(message, feedback, rounds))  # (N, S, n)
        loss = F.binary_cross_entropy_with_logits(Z, target.float() / (X - 1))
        opt.zero_grad()
        loss.backward()
        opt.step()
    for group, rate in zip(opt.param_groups, rates, strict=True):
        group["lr"] = rate
    message, feedback, target = batch_of_targets()
    with torch.no_grad():
        U = quantize(belief_map(encoder.beliefs(message, feedback, rounds)), X)
    return float((U == target).float().mean())
