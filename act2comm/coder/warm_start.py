"""Start the encoder at a designed round code (``model.init.code``; ours, not in the paper).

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
* ``random_code`` with ``model.init.search`` > 0: one round code for every round, drawn so,
  then improved by greedy entry flips on its exact bound and long-run reward
  (:func:`searched_round_code`); with ``model.init.by_start`` the searched code is then
  improved once more with one round code per start state s_tau (:func:`start_state_code`).

The fit is a cross-entropy on the encoder's own rollouts (so it sees the feedback it will
see), with its own generator, stepped by the encoder's training optimizer; training then goes
on from the fitted encoder and the optimizer's state.
"""

from __future__ import annotations

import time

import torch
import torch.nn.functional as F
from tqdm.auto import tqdm

from act2comm.bits import all_values
from act2comm.channel import EASChannel
from act2comm.coder.bound import bit_fractions
from act2comm.coder.encoder import Encoder, belief_map, previous_blocks
from act2comm.coder.quantizer import quantize
from act2comm.coder.spec import CodeSpec
from act2comm.coder.support import (
    Edges,
    flip_gains,
    hard_bound,
    mean_round_product,
    reward_gains,
    search_form,
)
from act2comm.coder.system import block_labels, message_blocks, transmit
from act2comm.mdp import cesaro_limit
from act2comm.theory.erasure_codes import simplex_generator


def every_start(code: torch.Tensor) -> torch.Tensor:
    """The round code (V, S, n) played from every start state: (S_start, V, S, n)."""
    return code[None].expand(code.shape[1], -1, -1, -1)


def every_round(code: torch.Tensor, rounds: int) -> torch.Tensor:
    """One round code for every round and start: (V, S, n) -> (l, S_start, V, S, n), or a
    code per start state (S_start, V, S, n) -> (l, S_start, V, S, n)."""
    if code.dim() == 3:
        code = every_start(code)
    return code[None].expand(rounds, -1, -1, -1, -1).clone()


def simplex_code(spec: CodeSpec, n_states: int) -> torch.Tensor:
    """The simplex round code in every round and state: (l, S, 2^mu, S, mu / R)."""
    G = torch.as_tensor(simplex_generator(spec.mu, spec.steps_per_round), dtype=torch.long)
    words = all_values(spec.mu) @ G % 2  # (2^mu, n_round)
    return every_round(words[:, None].expand(-1, n_states, -1), spec.rounds)


def policy_rows(policy: torch.Tensor, rows: int, n: int) -> torch.Tensor:
    """policy(.|s) (S, X) for every entry (row, s, t) of a code of ``rows`` rows and n steps,
    in that order: (rows * S * n, X) float64, for drawing codes with torch.multinomial."""
    S, X = policy.shape
    return policy.to(torch.float64)[None, :, None].expand(rows, S, n, X).reshape(-1, X)


def random_round_code(
    spec: CodeSpec, policy: torch.Tensor, T: torch.Tensor, draws: int, seed: int
) -> torch.Tensor:
    """Of ``draws`` codes with entries C[tau, v, s, t] ~ policy(.|s), the one whose rounds
    have the lowest union bound J, averaged over every start state: (l, S, 2^mu, S, mu / R),
    the same rules from every start."""
    gen, T = torch.Generator().manual_seed(seed), search_form(T)
    S, V, n = policy.shape[0], spec.n_symbols, spec.steps_per_round
    h, starts = bit_fractions(spec.mu).to(T.dtype), torch.arange(S)
    rows = policy_rows(policy, V, n)
    best, best_J = None, float("inf")
    for _ in range(draws):
        picks = torch.multinomial(rows, spec.rounds, replacement=True, generator=gen)
        code = picks.T.reshape(spec.rounds, V, S, n)
        J = sum(float(hard_bound(c.expand(S, -1, -1, -1), T, starts, h).mean()) for c in code)
        if J < best_J:
            best, best_J = code, J
    return best[:, None].expand(-1, S, -1, -1, -1).clone()


def round_chain(code: torch.Tensor, T: torch.Tensor | Edges) -> torch.Tensor:
    """The round-to-round chain on start states when the code is played with uniform values:
    M(s_tau, s') = mean_v [prod_t P_v(t)](s_tau, s'), for a round code (V, S, n) or a code per
    start state (S_start, V, S, n) (row s_tau from the rules played from s_tau). (S, S)."""
    M = mean_round_product(code if code.dim() == 4 else code[None], T)  # (A, S, S)
    if code.dim() == 3:
        return M[0]
    S = M.shape[1]
    return M[torch.arange(S), torch.arange(S)]


def round_start(code: torch.Tensor, T: torch.Tensor | Edges, initial_state: int) -> torch.Tensor:
    """The long-run distribution of a round's start state when the code is played back to
    back from ``initial_state`` with uniform values: the Cesaro limit of
    :func:`round_chain`, (S,) float64."""
    return torch.as_tensor(cesaro_limit(round_chain(code, T).numpy(), initial_state))


def code_value(code: torch.Tensor, T: torch.Tensor | Edges, r: torch.Tensor, initial_state: int):
    """(J, reward per step) of the round code (V, S, n) or code per start state (S_start, V,
    S, n) played back to back: the union bound and the exact long-run reward, both from the
    round-start distribution of :func:`round_start` (they are linear in it, coder/bound.py)."""
    w = round_start(code, T, initial_state)
    U, s0, weight = _scored(code, w)
    J = hard_bound(U, T, s0, bit_fractions(_mu(code)).to(T.dtype))
    return float(weight @ J), float(weight @ reward_gains(U, T, r, s0)[0])


def _scored(code: torch.Tensor, w: torch.Tensor):
    """What J and the reward of ``code`` at the start distribution w are summed from:
    (codebooks (A, V, S, n), their starts, weights (A,)). A round code is scored once from w
    itself (both are linear in it); a code per start state from each start s_tau with
    w(s_tau) > 0, weighted by w(s_tau)."""
    if code.dim() == 3:
        return code[None], w[None], torch.ones(1, dtype=w.dtype)
    starts = torch.nonzero(w > 0)[:, 0]
    return code[starts], starts, w[starts]


def _value_and_gains(code: torch.Tensor, T: torch.Tensor | Edges, r: torch.Tensor, w: torch.Tensor):
    """J and the reward per step of ``code`` at the start distribution w, and their exact
    changes (code's shape + (X,)) when one entry changes (coder/bound.py), each start's
    weighted as in :func:`_scored` (zero at the starts it leaves out)."""
    U, s0, weight = _scored(code, w)
    J, dJ = flip_gains(U, T, s0, bit_fractions(_mu(code)).to(T.dtype))
    reward, dR = reward_gains(U, T, r, s0)
    weight = weight.to(T.dtype)
    scale = weight[:, None, None, None, None]
    if code.dim() == 3:
        return float(weight @ J), float(weight @ reward), (scale * dJ)[0], (scale * dR)[0]
    full_dJ = torch.zeros(code.shape + (T.shape[1],), dtype=T.dtype)
    full_dR = torch.zeros_like(full_dJ)
    full_dJ[s0], full_dR[s0] = scale * dJ, scale * dR
    return float(weight @ J), float(weight @ reward), full_dJ, full_dR


def _mu(code: torch.Tensor) -> int:
    return code.shape[-3].bit_length() - 1


def evaluation_seconds(
    spec: CodeSpec, T: torch.Tensor | Edges, r: torch.Tensor, initial_state: int
) -> float:
    """The wall time of one evaluation of :func:`greedy_search`'s gains (the round-start
    distribution, J and the reward with their changes) on a uniformly drawn round code."""
    gen = torch.Generator().manual_seed(0)
    code = torch.randint(
        0, T.shape[1], (spec.n_symbols, T.shape[0], spec.steps_per_round), generator=gen
    )
    start = time.perf_counter()
    _value_and_gains(code, T, r, round_start(code, T, initial_state))
    return time.perf_counter() - start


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
    by_start: bool = False,
    bar=None,
) -> torch.Tensor:
    """One round code for every round (ours): the lowest J met that meets the reward ``level``
    (J alone for None) of ``restarts`` independent searches (:func:`search_from_draws`, seeds
    seed, seed + 1, ...), whose local optima differ widely (docs/tradeoff.md). ``by_start``: that
    code is then searched further as one code per start state (:func:`start_state_code`). Returns
    (l, S_start, V, S, n). The search runs on T's support where it is sparse
    (coder/support.py); ``bar``: :func:`greedy_search`'s."""
    floor, T = -float("inf") if level is None else level, search_form(T)
    found = []
    for i in range(restarts):
        code = search_from_draws(
            spec, policy, T, r, floor, draws, flips, initial_state, seed + i, bar
        )
        J, reward = code_value(code, T, r, initial_state)
        found.append((reward < floor, J, i, code))
    code = min(found)[3]
    if by_start:
        code = start_state_code(code, T, r, floor, flips, initial_state)
    return every_round(code, spec.rounds)


def start_state_code(
    code: torch.Tensor,
    T: torch.Tensor | Edges,
    r: torch.Tensor,
    floor: float,
    flips: int,
    initial_state: int,
) -> torch.Tensor:
    """A code per start state (ours): the round code (V, S, n), copied to every start state
    s_tau, then up to ``flips`` greedy entry changes of the copies one at a time
    (:func:`greedy_search`). The encoder sees s_tau (the last state of the previous round's
    feedback), so it can play such a code; the receiver sees it too. J and the reward stay
    linear in the start distribution w: J = sum_s w(s) J_s(C_s), each start's copy scored
    from its own start. Returns (S_start, V, S, n), never worse in J than the round code at
    a met ``floor``."""
    return greedy_search(every_start(code).clone(), T, r, floor, flips, initial_state)


def search_from_draws(
    spec: CodeSpec,
    policy: torch.Tensor,
    T: torch.Tensor | Edges,
    r: torch.Tensor,
    floor: float,
    draws: int,
    flips: int,
    initial_state: int,
    seed: int,
    bar=None,
) -> torch.Tensor:
    """Of ``draws`` round codes (V, S, n) with entries ~ policy(.|s), the one of lowest J +
    10 (shortfall of the long-run reward below ``floor``), then searched by
    :func:`greedy_search`."""
    gen = torch.Generator().manual_seed(seed)
    S, V, n = policy.shape[0], spec.n_symbols, spec.steps_per_round
    rows = policy_rows(policy, V, n)

    def key(code):
        J, reward = code_value(code, T, r, initial_state)
        return J + 10.0 * max(0.0, floor - reward), J, reward

    drawn = [torch.multinomial(rows, 1, generator=gen).reshape(V, S, n) for _ in range(draws)]
    code = min((key(c) + (c,) for c in drawn), key=lambda d: d[0])[-1]
    return greedy_search(code, T, r, floor, flips, initial_state, bar=bar)


def greedy_search(
    code: torch.Tensor,
    T: torch.Tensor | Edges,
    r: torch.Tensor,
    floor: float,
    flips: int,
    initial_state: int,
    patience: int = 50,
    bar=None,
    gains=None,
) -> torch.Tensor:
    """Up to ``flips`` greedy single-entry changes of the code (a round code or a code per
    start state), each the one that lowers J most among those that keep the reward at or
    above ``floor`` (while it is below: the one that raises it at the least cost in J), J and
    the reward changes exact at the current round-start distribution (coder/bound.py).
    Stops after ``patience`` flips without a new best (the start distribution moves with the
    code, so the greedy path can cycle); returns the best code met that meets ``floor``, else
    the start. ``bar``: a tqdm bar, advanced a flip at a time (and by the flips left when the
    search stops). ``gains``: code -> (J, reward, dJ, dR) in place of the round code's
    (coder/chained.py's chained codes)."""
    X = T.shape[1]
    if gains is None:

        def gains(code):
            return _value_and_gains(code, T, r, round_start(code, T, initial_state))

    best, best_J, stale = code, float("inf"), 0
    for done in range(flips + 1):
        J, reward, dJ, dR = gains(code)  # changes: code's shape + (X,)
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
        code = code.flatten().index_put((where // X,), where % X).reshape(code.shape)
        if bar is not None:
            bar.update()
            bar.set_postfix(J=f"{best_J:.3g}", reward=f"{reward:.4g}")
    if bar is not None:
        bar.update(flips - done)
    return best


def codewords(
    bits: torch.Tensor, starts: torch.Tensor, code: torch.Tensor, spec: CodeSpec
) -> torch.Tensor:
    """The rules the code (l, S_start, V, S, n) sends for messages (N, k) whose rounds start
    in states ``starts`` (N, l): (N, S, n), round tau's steps holding C[tau, s_tau, value of
    block tau]; a chained code (l, S_start, V, ..., V, S, n) of m blocks before
    (coder/chained.py) holds C[tau, s_tau, v_{tau-m}, ..., v_{tau-1}, v_tau] there."""
    labels = block_labels(bits, spec)  # (N, l)
    keys = [previous_blocks(labels, j) for j in range(code.dim() - 5, 0, -1)] + [labels]
    rows = code[(torch.arange(spec.rounds), starts, *keys)]  # (N, l, S, n_round)
    return rows.permute(0, 2, 1, 3).reshape(bits.shape[0], code.shape[-2], -1)


def fit_targets(actions: torch.Tensor, n_actions: int) -> torch.Tensor:
    """The sigmoid(z) the fit teaches for each action x of ``actions``: x / (|X| - 1), which
    lies at the place x / (|X| - 1) of x's quantizer bin [x / |X|, (x + 1) / |X|). Where that
    place is within a quarter bin of an edge (an interior action of more than 5), the bin's
    center (x + 1/2) / |X| instead: at 40 actions, 38 / 39 is 1/39 of a bin below the next
    one, and a fit to it put 2% of the entries of a code in the next bin. Up to 5 actions
    (the paper's MDPs) every target is x / (|X| - 1)."""
    x = actions.float()
    place = x / max(1, n_actions - 1)
    edge = ((place < 0.25) | (place > 0.75)) & (x > 0) & (x < n_actions - 1)
    return torch.where(edge, (x + 0.5) / n_actions, place)


def fit_to_code(
    encoder: Encoder,
    channel: EASChannel,
    code: torch.Tensor,
    steps: int,
    batch: int,
    seed: int,
    opt: torch.optim.Optimizer,
    lr: float,
    progress: bool = False,
) -> float:
    """Fit ``encoder`` to the code (l, S_start, 2^mu, S, n_round) in every state row; returns the
    fraction of a fresh batch's codeword entries (all states) that quantize to the code's
    action. Action x is taught as sigmoid(z) -> :func:`fit_targets`, inside the quantizer's
    bin of x (0 and 1 for binary actions). ``opt`` steps the encoder: the training's own optimizer,
    so training goes on with the fit's moments rather than a fresh Adam's. The fit runs at
    rate ``lr``; the optimizer's own rates are restored after it. ``progress``: a bar in steps."""
    spec, gen = encoder.spec, torch.Generator().manual_seed(seed)
    rates = [group["lr"] for group in opt.param_groups]
    for group in opt.param_groups:
        group["lr"] = lr
    rounds, X = list(range(spec.rounds)), channel.n_actions

    def batch_of_targets():
        bits = torch.randint(0, 2, (batch, spec.k), generator=gen, device="cpu")
        s0 = torch.randint(0, channel.n_states, (batch,), generator=gen, device="cpu")
        message = message_blocks(bits, spec).to(encoder.device)
        sent = transmit(encoder, channel, message, s0, gen)  # its own rollouts
        starts = sent.states[:, :: spec.steps_per_round][:, : spec.rounds].cpu()  # s_tau
        return message, sent.feedback, codewords(bits, starts, code, spec).to(encoder.device)

    for _ in tqdm(range(steps), desc="fitting the encoder", unit="step", disable=not progress):
        message, feedback, target = batch_of_targets()
        Z = belief_map(encoder.beliefs(message, feedback, rounds))  # (N, S, n)
        loss = F.binary_cross_entropy_with_logits(Z, fit_targets(target, X))
        opt.zero_grad()
        loss.backward()
        opt.step()
    for group, rate in zip(opt.param_groups, rates, strict=True):
        group["lr"] = rate
    message, feedback, target = batch_of_targets()
    with torch.no_grad():
        U = quantize(belief_map(encoder.beliefs(message, feedback, rounds)), X)
    return float((U == target).float().mean())
