"""Our additions to Algorithm 1, each a named strategy that the LightningModule's iteration
(training/module.py) calls in one place. Each one's default is the paper's setting:

* :class:`LambdaSchedule` -- the weight lambda of L_all = L_com + lambda L_cont: fixed (the
  paper), ramped up over a warm-up, or moved by dual ascent on the reward
  (``model.control.update``);
* :class:`ControlLoss` -- L_cont on the codeword's frequencies f_U (the paper) or on the
  actions the rollout played (``model.control.of=played``), and its hard counterpart, the
  control MSE that is logged;
* :class:`CommunicationLoss` -- L_com of the encoder step: through the critic (the paper)
  or, with ``model.loss.encoder=bound|search``, the rounds' union-Bhattacharyya bound from the
  known T (coder/bound.py), which needs no critic;
* :class:`DecoderTail` -- after ``model.tail.encoder_iterations`` the decoder trains alone on
  the code as it stands, or on the best one that met the reward level
  (``model.tail.start=best_met``);
* :class:`LearningRates` -- constant rates (the paper), a cosine decay over the budget
  (``model.optim.schedule=cosine``), and the decoder's own decay over the decoder-only tail;
* :func:`warm_start_code` -- the designed round code a fresh run's encoder is first fitted
  to (``model.init.code``; none in the paper).
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F
from lightning.pytorch.utilities import rank_zero_info
from tqdm.auto import tqdm

from act2comm.coder.chained import chain_evaluation_seconds, searched_chained_codes
from act2comm.coder.objective import encoder_objective
from act2comm.coder.quantizer import (
    hard_frequencies,
    played_counts,
    played_mse,
    soft_actions,
    soft_frequencies,
)
from act2comm.coder.support import Edges, search_form
from act2comm.coder.system import Transmission
from act2comm.coder.target import aimed_level
from act2comm.coder.warm_start import (
    evaluation_seconds,
    random_round_code,
    searched_round_code,
    simplex_code,
)
from act2comm.config import (
    ControlConfig,
    InitConfig,
    LossConfig,
    OptimConfig,
    SearchConfig,
    TailConfig,
)


class LambdaSchedule:
    """lambda at each iteration. ``value`` is lambda before the warm-up ramp; with
    ``model.control.update=dual`` it moves after every iteration (and is saved with the
    checkpoint)."""

    def __init__(self, control: ControlConfig, reward_goal: float):
        self.value = control.lam
        self.warmup, self.update = control.warmup, control.update
        self.dual_lr, self.floor = control.dual_lr, control.lam_min
        self.reward_goal = reward_goal  # V(pi): what model.control.update=dual aims at

    def __call__(self, iteration: int) -> float:
        """lambda, ramped up linearly over the first ``model.control.warmup`` iterations (ours: the
        code learns to communicate before the control loss pulls its rows to pi)."""
        ramp = 1.0 if self.warmup <= 0 else min(1.0, iteration / self.warmup)
        return self.value * ramp

    def step(self, iteration: int, reward: float) -> None:
        """``model.control.update=dual`` (ours, in place of a lambda search): after every iteration
        log(lambda) += dual_lr (V(pi) - reward of the iteration's rollout), clipped to
        [lam_min, 1e4], a multiplicative dual-ascent step on the constraint reward >= V(pi);
        lambda grows while the code earns too little and shrinks while it earns more.
        ``model.control.lam_min`` (1e-3 by default) keeps the reward in the search encoder's flips
        (docs/tradeoff.md)."""
        if self.update == "dual" and iteration > self.warmup:
            lam = self.value * np.exp(self.dual_lr * (self.reward_goal - reward))
            self.value = float(np.clip(lam, self.floor, 1e4))


class LearningRates:
    """The factors on the critic's, encoder's and decoder's learning rates at each iteration:
    1 throughout (the paper's setting), or with ``model.optim.schedule=cosine`` (ours) a cosine
    decay to ``model.optim.min_ratio`` over the budget; after ``model.tail.encoder_iterations`` the
    decoder's decays over what is left. The iteration is read from ``iteration()`` (the module's
    count), so a resumed run stays on its schedule."""

    def __init__(self, optim: OptimConfig, tail: TailConfig, iterations: int, iteration):
        self.cosine, self.floor = optim.schedule == "cosine", optim.min_ratio
        self.limit = tail.encoder_iterations
        self.total, self.iteration = iterations, iteration

    @property
    def constant(self) -> bool:
        return not self.cosine and self.limit is None

    def factors(self) -> list:
        """One factor function per optimizer (critic, encoder, decoder), for LambdaLR."""
        factors = [self._cosine(0) if self.cosine else (lambda _: 1.0)] * 3
        if self.limit is not None:
            factors[2] = self._cosine(self.limit)
        return factors

    def _cosine(self, start: int):
        """1 until iteration ``start``, then a cosine decay to the floor at the budget's end."""
        span = max(1, self.total - start)

        def factor(_) -> float:
            done = min(max(int(self.iteration()) - start, 0), span)
            return self.floor + (1 - self.floor) * 0.5 * (1 + math.cos(math.pi * done / span))

        return factor


class ControlLoss:
    """L_cont = MSE(pi, f_hat) (Sec. 5 (4)) on the codeword's frequencies (the paper), or
    with ``model.control.of=played`` (ours) on the frequencies of the soft actions at the entries
    the rollout played: a code can match f_U to pi in every row and still play other
    actions on the path (docs/tradeoff.md)."""

    def __init__(self, on: str, gamma: float, n_states: int, n_actions: int):
        self.on, self.gamma, self.n_states, self.n_actions = on, gamma, n_states, n_actions

    def __call__(self, Z: torch.Tensor, states: torch.Tensor, pi: torch.Tensor) -> torch.Tensor:
        X = self.n_actions
        if self.on == "codeword":
            f_hat = soft_frequencies(Z, X, self.gamma)  # eq. for f_hat, Sec. 5 (4)
            return F.mse_loss(f_hat, pi.expand_as(f_hat))  # L_cont = MSE(pi, f_hat)
        rows, steps = (torch.arange(m, device=Z.device) for m in states[:, :-1].shape)
        z = Z[rows[:, None], states[:, :-1], steps]  # Z[s_t, t]: (B, n)
        return self._played(soft_actions(z, X, self.gamma), states, pi)

    def hard(self, sent: Transmission, pi: torch.Tensor) -> torch.Tensor:
        """The hard counterpart of L_cont: f_U (or the played actions' frequencies) against
        pi, what ``train/control_mse`` and ``val/control_mse`` log."""
        if self.on == "played":
            return self._played(F.one_hot(sent.actions, self.n_actions).float(), sent.states, pi)
        f = hard_frequencies(sent.U, self.n_actions)
        return F.mse_loss(f, pi.expand_as(f))

    def _played(self, A: torch.Tensor, states: torch.Tensor, pi: torch.Tensor) -> torch.Tensor:
        """sum_s w(s) mean_x (f(x|s) - pi(x|s))^2 over the played frequencies f."""
        return played_mse(*played_counts(A, states[:, :-1], self.n_states), pi)


class CommunicationLoss:
    """L_com = CE(critic(Z), labels) (the paper: the critic stands in for channel and
    decoder), or (ours) the union-Bhattacharyya bound J of the rounds on the known T:
    ``bound`` descends its gradient, ``search`` makes greedy flips on it that the encoder
    fits (``search_*``: how many flips, their weight, the messages scored, the anchor)."""

    def __init__(self, loss: LossConfig, search: SearchConfig):
        self.mode, self.uses_critic = loss.encoder, loss.encoder == "critic"
        self.gamma, self.search = loss.bound_gamma, search

    def __call__(
        self, Z, labels, critic, encoder, T, r, message, sent, lam: float, iteration: int = 0
    ) -> tuple:
        """(L_com, what it logs) for belief maps Z of the rollout ``sent`` at ``iteration``."""
        if self.uses_critic:
            return F.cross_entropy(critic(Z).flatten(0, 1), labels.flatten()), {}
        loss, J = encoder_objective(
            encoder,
            T,
            message,
            sent.feedback,
            sent.states,
            mode=self.mode,
            gamma=self.gamma,
            flips=self.search.flips,
            flip_weight=self.search.weight,
            r=r,
            reward_weight=lam,
            messages=self.search.messages,
            anchor=self.search.anchor,
            rounds=scored_rounds(self.search.rounds, encoder.spec.rounds, iteration),
        )
        return loss, {"train/J": J}


def scored_rounds(count: int | None, rounds: int, iteration: int) -> list[int] | None:
    """``model.search.rounds``: the window of ``count`` rounds scored at ``iteration``, moved
    on by ``count`` each iteration (None: every round)."""
    if count is None or count >= rounds:
        return None
    return [(iteration * count + j) % rounds for j in range(count)]


class DecoderTail:
    """``model.tail.encoder_iterations`` (ours): critic and encoder train only that many iterations,
    then the decoder alone polishes the fixed code, with its optimizer as it was
    (``model.tail.optimizer=resumed``) or anew (``fresh``). ``best`` holds the networks of the best
    validation that met the reward level (``model.tail.start=best_met``; saved with the
    checkpoint)."""

    def __init__(self, tail: TailConfig):
        self.limit = tail.encoder_iterations
        self.fresh_optimizer = tail.optimizer == "fresh"
        self.from_best = tail.start == "best_met"
        self.best: dict = {}

    def decoder_only(self, iteration: int) -> bool:
        """Past ``model.tail.encoder_iterations``: the decoder trains alone."""
        return self.limit is not None and iteration >= self.limit

    def starts(self, iteration: int) -> bool:
        """This is the first decoder-only iteration."""
        return self.limit is not None and iteration == self.limit

    def keep(self, validation: dict, encoder, decoder) -> None:
        """After a validation: its networks, if it met the reward level at a lower BER than
        the best kept so far."""
        best = self.best
        if not self.from_best or not validation["meets_reward"]:
            return
        if best and best["ber"] <= validation["ber"]:
            return
        kept = {key: validation[key] for key in ("iteration", "ber", "reward")}
        self.best = {**kept, **_snapshot(encoder, decoder)}

    def keep_fitted(self, reward: float, level: float, agreement: float, encoder, decoder):
        """Before the first iteration: the encoder fitted to a searched code whose exact
        long-run reward meets ``level``, where every sampled entry agreed (``agreement``), is
        the first code that met it (BER not yet measured: any validation that meets the
        level replaces it). On Taxi and a random (16, 40) MDP the encoder's steps lowered
        the reward below the level at every validation; the tail then starts from this."""
        if not self.from_best or self.best or agreement < 1.0 or reward < level:
            return
        kept = {"iteration": 0, "ber": float("inf"), "reward": reward}
        self.best = {**kept, **_snapshot(encoder, decoder)}

    def restore(self, validation: dict, encoder, decoder, decoder_optimizer) -> None:
        """At the tail's start (``model.tail.start=best_met``): where the last validation missed
        the reward level, the encoder and decoder go back to those of the best validation
        that met it, so the tail polishes a code that can be chosen (the decoder's optimizer
        starts anew: its state was that of the other weights; docs/tradeoff.md)."""
        best = self.best
        if not self.from_best or validation.get("meets_reward", True):
            return
        if not best:
            rank_zero_info(
                "tail.start=best_met: no validation met the reward level; the tail polishes "
                "the code as it stands"
            )
            return
        encoder.load_state_dict(best["encoder"])
        decoder.load_state_dict(best["decoder"])
        decoder_optimizer.reset()
        measured = f"BER {best['ber']:.3g}" if best["iteration"] else "the fitted code"
        rank_zero_info(
            f"model.tail.start=best_met: the code of iteration {best['iteration']} (reward "
            f"{best['reward']:.4f}, {measured}) replaces the last one (reward "
            f"{validation['reward']:.4f}, below the level)"
        )


def _snapshot(encoder, decoder) -> dict:
    """Copies of the two networks' weights, as :class:`DecoderTail` keeps them."""
    nets = (("encoder", encoder), ("decoder", decoder))
    return {
        name: {k: t.detach().clone() for k, t in net.state_dict().items()} for name, net in nets
    }


def warm_start_code(
    init: InitConfig,
    spec,
    mdp,
    pi: torch.Tensor,
    level: float | None,
    seed: int,
    progress: bool = True,
    chain_memory: int = 1,
) -> torch.Tensor:
    """``model.init.code=simplex|random_code`` (ours, coder/warm_start.py): the round code a
    fresh run's encoder is first fitted to -- the simplex code, one drawn from the target
    policy pi (the best of ``init.draws`` by the union bound), or with ``init.search`` one
    drawn and then searched on the exact bound and long-run reward at the reward ``level``
    (per start state with ``init.by_start``), with ``init.chain`` then the chained code keyed
    by ``chain_memory`` blocks before (``model.net.chain_memory``); ``progress``: the search's
    bar."""
    T = torch.tensor(mdp.T)
    if init.code == "simplex":
        return simplex_code(spec, mdp.n_states)
    if not init.search:
        return random_round_code(spec, pi, T.float().double(), init.draws, seed)
    if level is not None:  # aim above V: the fit and the flips may lose a little
        level = aimed_level(mdp, level, init.aim)
    T, r = search_form(T), torch.tensor(mdp.r)
    evaluation = evaluation_seconds(spec, T, r, mdp.initial_state)
    steps = init.restarts * init.search
    most = steps * evaluation
    form = f"{len(T.src)} edges" if isinstance(T, Edges) else f"dense, {mdp.n_states}^2 pairs"
    chain = ""
    memory = chain_memory if init.chain else 0
    if memory:
        G = Edges.of(torch.tensor(mdp.T))
        times = [
            chain_evaluation_seconds(spec.mu, spec.steps_per_round, G, r, mdp.initial_state, m)
            for m in range(1, memory + 1)
        ]
        most += 2 * init.search * sum(times)
        chain = (
            f", then a chained code from it keyed by up to {memory} blocks before (2 searches "
            f"a memory; one evaluation of their gains takes "
            + " to ".join(f"{t:.2g}" for t in times)
            + " s)"
        )
    rank_zero_info(
        f"model.init.code={init.code}: searching one round code ({init.restarts} searches of "
        f"at most {init.search} flips)"
        + (", then one per start state" if init.by_start else "")
        + chain
        + f", then fitting the encoder to it ({init.steps} steps). One evaluation of the flip "
        f"gains takes {evaluation:.2g} s ({form}): at most {steps} of them; the search takes "
        f"{most / 60:.1f} min at most, and stops after 50 flips without a better code"
    )
    searches = init.restarts + 2 * memory  # a chained search from two starts a memory
    bar = tqdm(total=searches * init.search, desc="code search", unit="flip", disable=not progress)
    with bar:
        code = searched_round_code(
            spec,
            pi,
            T,
            r,
            level,
            draws=init.draws,
            flips=init.search,
            restarts=init.restarts,
            initial_state=mdp.initial_state,
            seed=seed,
            by_start=init.by_start,
            bar=bar,
        )
        if not init.chain:
            return code
        *_, chained = searched_chained_codes(  # the last: keyed by ``memory`` blocks
            code, mdp, spec, level, pi, init.draws, init.search, seed, memory, bar=bar
        )
        return chained
