"""Reward-constrained posterior matching over the EAS channel (Horstein; Shayevitz & Feder),
a scheme beyond the paper: ``python evaluate.py scheme=posterior_matching``.

The feedback of this channel is perfect -- the transmitter sees every state the receiver
sees -- so it can track the receiver's exact posterior over all 2^k messages. At step t both
sides order the messages by that posterior (descending; ties by message index), lay them
end to end on [0, 1) with lengths equal to their posterior masses, and give every message a
point theta_m = F_m + u_t p_m inside its own interval, F_m being the mass before it and u_t
a uniform both sides draw from a common seed (the shared randomness that splits a boundary
message between groups without losing information). Cutting [0, 1) at the cumulative
target policy pi(.|s) into |X| consecutive groups gives each message an action for every
state: the decision rule u_t(s) = the group of theta_m under pi(.|s). The transmitter plays
the true message's rule at s_t; both sides then update p_m <- p_m T(s_{t+1} | s_t, u_t^m(s_t))
/ Z. Because the true message's point is uniform on [0, 1) given the receiver's view, the
action is distributed exactly as pi(.|s_t) at every step: with pi = pi*_V of Theorem 2 the
long-run reward is V by construction. After n steps the receiver decodes by MAP (block or
bitwise) from the posterior.

Two forms of the same scheme: ``form=table`` (the default) keeps all 2^k posteriors
(k <= 20); ``form=intervals`` (any k up to :data:`act2comm.schemes.intervals.MAX_K`) keeps
them as classes of consecutive message indices (schemes/intervals.py), tested against the
table form. The two break ties between posteriors that are equal but for a rounding each its
own way, so on the paper's MDPs they send some messages along different paths.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from act2comm.bits import bit_weights
from act2comm.channel import EASChannel, action_dtype
from act2comm.coder.spec import CodeSpec
from act2comm.coder.system import Transmission
from act2comm.errors import ConfigError
from act2comm.mdp import TabularMDP
from act2comm.runtime.compiled import threads
from act2comm.schemes import intervals, kernels
from act2comm.schemes.map_decoder import (
    MAP_DECODERS,
    MapDecoder,
    check_enumerable,
    decide_bits,
)

MAX_K = 20  # the table form: exact posteriors over 2^k messages
ORDERS = ("posterior", "index")  # how messages are laid on [0, 1) at each step
FORMS = ("intervals", "table")  # the posterior as classes of indices, or as 2^k numbers
MAX_BYTES = 2 << 30  # either form's arrays for one batch
CHUNK = 1024  # the interval form's rows per kernel call (its scratch arrays' rows)
CHUNK_BYTES = 256 << 20  # the table form's per-candidate arrays for one chunk of messages


class PosteriorMatching:
    decoders = MAP_DECODERS

    def __init__(
        self,
        mdp: TabularMDP,
        spec: CodeSpec,
        policy: np.ndarray,
        seed: int,
        order: str = "posterior",
        form: str = "table",
    ):
        if order not in ORDERS:
            raise ConfigError(f"posterior matching order must be one of {ORDERS}, got {order!r}")
        if form not in FORMS:
            raise ConfigError(f"posterior matching form must be one of {FORMS}, got {form!r}")
        self.order, self.form = order, form
        if form == "table" and spec.k > MAX_K:
            raise ConfigError(
                f"posterior matching's table form keeps 2^k posteriors: k = {spec.k} > {MAX_K}; "
                "form=intervals runs at any k"
            )
        if spec.k > intervals.MAX_K:
            raise ConfigError(
                f"posterior matching keeps a message's posterior 2^-k as a float64: "
                f"k = {spec.k} > {intervals.MAX_K}; the learned coder (decoder=neural or beam) "
                "has no such limit"
            )
        self.mdp, self.spec, self.channel = mdp, spec, EASChannel(mdp)
        self.target = np.asarray(policy, dtype=float)
        self.M, self.weights = 2**spec.k, bit_weights(spec.k)
        cdf = torch.tensor(self.target, dtype=torch.float64).cumsum(1)
        self.inner_cuts = cdf[:, :-1].contiguous()  # (S, X - 1): the group boundaries
        self.cuts = self.inner_cuts.numpy()
        self.T = np.ascontiguousarray(mdp.T, dtype=np.float64)
        self.cdf_rows = self.channel.cdf_rows.numpy()  # the channel's inverse CDF, as it steps
        self.shared = torch.Generator().manual_seed(seed + 7919)  # the common randomness
        self.receiver = _Receiver(self, seed) if form == "table" else _IntervalReceiver(self, seed)
        self._last = None  # (states, shared uniforms, posterior) of the last transmission

    def _candidate_bytes(self) -> int:
        """The table form's bytes per message and candidate while it runs: the posterior (8),
        its column, its place in the order and in the group lists (:meth:`_index` each) and
        its group (the action's type)."""
        return 8 + 3 * self._index().itemsize + action_dtype(self.mdp.n_actions).itemsize

    def _index(self) -> np.dtype:
        """The type of a column: int16 up to 2^15 messages, else int32."""
        return np.dtype(np.int16 if self.M <= 2**15 else np.int32)

    def _chunk_rows(self) -> int:
        """The messages one pass of :meth:`_rows` takes at a time: :data:`CHUNK_BYTES` of
        per-candidate arrays, batch 4096 at k = 12 in one pass."""
        return max(1, CHUNK_BYTES // (self.M * self._candidate_bytes()))

    def _check_batch(self, batch: int) -> None:
        """The table form's arrays, counted before any is made: the final (B, M) posterior
        (8 bytes a candidate), the decision rules (B, S, n) in a byte or two an action, and
        one chunk's per-candidate arrays (:meth:`_chunk_rows`) with a compaction's copy of
        the posteriors and columns (half the columns)."""
        rows = min(batch, self._chunk_rows())
        rules = self.mdp.n_states * self.spec.n * action_dtype(self.mdp.n_actions).itemsize
        chunk = rows * self.M * (self._candidate_bytes() + (8 + self._index().itemsize) // 2)
        need = batch * (self.M * 8 + rules) + chunk
        if need > MAX_BYTES:
            raise ConfigError(
                f"posterior matching's table form takes {need / 2**30:.1f} GiB at batch_size = "
                f"{batch} (the batch's 2^k posteriors and decision rules); use batch_size <= "
                f"{max(1, (MAX_BYTES - chunk) // (self.M * 8 + rules))}, or form=intervals"
            )

    def _run(self, states, u, noise, true, send: bool):
        """Posterior matching over a batch, :meth:`_chunk_rows` messages at a time: the final
        posteriors (B, M) and, with ``send``, the drawn states (in place), the actions and
        the decision rules. A message's posterior is its own, but a chunk drops the columns
        of posterior 0 when its own widest row allows, so a batch run in several chunks may
        sum a normaliser in another order than in one: its posteriors then agree to a
        rounding, and a tie up to a rounding (Catch the Ball has them) may go the other way.
        Batches that fit :data:`CHUNK_BYTES` (4096 messages at k = 12) run in one pass."""
        B, n, S, M = states.shape[0], self.spec.n, self.mdp.n_states, self.M
        self._check_batch(B)
        full = np.zeros((B, M))
        actions = np.zeros((B, n), np.int64)
        U = np.zeros((B, S, n), action_dtype(self.mdp.n_actions))
        true_col, states_ = true.numpy(), states.numpy()
        step = self._chunk_rows()
        threads()
        for a in range(0, B, step):
            rows = slice(a, a + step)
            post, cand = self._rows(
                states_[rows], u[rows], noise[rows], true_col[rows], send, actions[rows], U[rows]
            )
            np.put_along_axis(full[rows], cand, post, axis=1)
        return torch.from_numpy(full), torch.from_numpy(actions), torch.from_numpy(U)

    def _rows(self, states, u, noise, true_col, send, actions, U):
        """Posterior matching over some messages, step by step in compiled loops
        (schemes/kernels.py): their posteriors on the columns ``cand`` (those still alive
        and some of 0) and, with ``send``, the drawn states, the actions and the decision
        rules, written in place. The normaliser Z is torch's sum over the same (B, W)
        columns as the tensor form (those of posterior 0 dropped once they are half of
        them), so every posterior is the tensor form's on the same messages to the last
        bit."""
        B, M, X = states.shape[0], self.M, self.mdp.n_actions
        post = torch.full((B, M), 1.0 / M, dtype=torch.float64)
        cand = np.tile(np.arange(M, dtype=self._index()), (B, 1))
        order, alive = cand.copy(), np.full(B, M)
        x, members = np.zeros((B, M), action_dtype(X)), np.empty_like(cand)
        true_col, by_posterior = true_col.copy(), self.order == "posterior"
        for t in range(self.spec.n):
            kernels.matching_step(
                post.numpy(),
                order,
                alive,
                x,
                self.cuts,
                self.T,
                self.cdf_rows,
                states,
                u.numpy(),
                noise.numpy(),
                true_col,
                send,
                actions,
                U,
                t,
            )
            z = post.sum(1)  # Bayes' normaliser, summed as the tensor form sums it
            kernels.matching_order(
                post.numpy(), order, alive, x, z.numpy(), members, X, by_posterior
            )
            width = int(alive.max())
            if width <= post.shape[1] // 2:
                new = torch.empty(B, width, dtype=torch.float64), np.empty((B, width), cand.dtype)
                kernels.compact(post.numpy(), cand, order, alive, true_col, new[0].numpy(), new[1])
                post, cand = new
        return post.numpy(), cand

    @torch.no_grad()
    def transmit(self, bits: torch.Tensor, slots: torch.Tensor, gen: torch.Generator):
        B, n = bits.shape[0], self.spec.n
        self._last = None  # the previous batch's posterior goes before this one's is made
        u = torch.rand(B, n, generator=self.shared, dtype=torch.float64)
        noise = torch.rand(B, n, generator=gen, dtype=torch.float64)
        states = torch.empty(B, n + 1, dtype=torch.long)
        states[:, 0] = slots
        if self.form == "table":
            true = (bits * self.weights).sum(1)  # the message's index
            post, actions, U = self._run(states, u, noise, true, send=True)
        else:
            post, actions, U = self._run_intervals(states, u, noise, bits, send=True)
        self._last = (states, u, post)
        return Transmission(None, U, states, actions, None)

    def _run_intervals(self, states, u, noise, bits, send: bool):
        """Posterior matching over a batch in the interval form (schemes/intervals.py): the
        final classes (:class:`Classes`) and, with ``send``, the drawn states (in place), the
        actions and the decision rules."""
        B, n, S, X, k = (
            states.shape[0],
            self.spec.n,
            self.mdp.n_states,
            self.mdp.n_actions,
            self.spec.k,
        )
        K, capacity = intervals.limbs_for(k), 1 + n * (X - 1)
        rows = min(B, CHUNK)
        # bytes: each row's classes (start, size, post), decision rules and actions, and one
        # chunk's scratch (the same classes again and two index arrays)
        per_row = capacity * (2 * K + 1) * 8 + n * (S * action_dtype(X).itemsize + 8)
        scratch_bytes = rows * capacity * (2 * K + 3) * 8
        need = B * per_row + scratch_bytes
        if need > MAX_BYTES:
            raise ConfigError(
                f"posterior matching's classes take {need / 2**30:.1f} GiB at batch_size = {B} "
                f"(up to {capacity} classes of {K} words a message); use batch_size <= "
                f"{max(1, (MAX_BYTES - scratch_bytes) // per_row)}"
            )
        start, size = np.zeros((B, capacity, K), np.uint64), np.zeros((B, capacity, K), np.uint64)
        size[:, 0, k // 64] = np.uint64(1) << np.uint64(k % 64)  # one class: all 2^k messages
        post, count = np.zeros((B, capacity)), np.ones(B, np.int64)
        post[:, 0] = 2.0**-k
        actions = np.zeros((B, n), np.int64)
        U = np.zeros((B, S, n), action_dtype(X))
        true = intervals.from_bits(bits.numpy(), K)
        threads()
        scratch = (
            np.empty((rows, capacity, K), np.uint64),
            np.empty((rows, capacity, K), np.uint64),
            np.empty((rows, capacity)),
            np.empty((rows, capacity), np.int64),
            np.empty((rows, capacity), np.int64),
            np.empty((rows, 2 * X + 1), np.int64),
            np.empty((rows, 4, K), np.uint64),
        )
        states_, u_, noise_ = states.numpy(), u.numpy(), noise.numpy()
        for a in range(0, B, rows):
            b = min(a + rows, B)
            intervals.matching_steps(
                start[a:b],
                size[a:b],
                post[a:b],
                count[a:b],
                self.cuts,
                self.T,
                self.cdf_rows,
                states_[a:b],
                u_[a:b],
                noise_[a:b],
                true[a:b],
                send,
                actions[a:b],
                U[a:b],
                self.order == "posterior",
                *(w[: b - a] for w in scratch),
            )
        return Classes(start, size, post, count), torch.from_numpy(actions), torch.from_numpy(U)

    @torch.no_grad()
    def classes(self, states: torch.Tensor, u: torch.Tensor) -> Classes:
        """The receiver's posterior in the interval form after s_0 .. s_n."""
        none = torch.zeros(states.shape[0], self.spec.k, dtype=torch.long)  # nothing is sent
        return self._run_intervals(states.contiguous(), u, u, none, send=False)[0]

    @torch.no_grad()
    def posterior(self, states: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """The receiver's posterior after s_0 .. s_n, given the shared uniforms: (B, M), from
        either form (the interval form's classes written out, k <= 20)."""
        if self.form == "intervals":
            return self.classes(states, u).table(self.spec.k)
        B = states.shape[0]
        none = torch.full((B,), -1, dtype=torch.long)  # no true message: nothing is sent
        return self._run(states.contiguous(), u, u, none, send=False)[0]

    def received(self, states: torch.Tensor):
        """The receiver's posterior after ``states`` in this scheme's form (a (B, M) table or
        :class:`Classes`). The shared uniforms of a batch are those its transmission drew;
        when the states are those the transmitter just produced, its copy of the receiver's
        posterior is the same computation on the same inputs and is reused (a test checks
        that recomputing it from the states alone gives the same numbers)."""
        last_states, u, kept = self._last
        if torch.equal(states, last_states):
            return kept
        return self.classes(states, u) if self.form == "intervals" else self.posterior(states, u)

    def decode(self, states: torch.Tensor, rules=MAP_DECODERS) -> dict[str, torch.Tensor]:
        return self.receiver.decode(states, rules)


class Classes(NamedTuple):
    """The interval form's posterior: row b's classes are the messages
    ``start[b, c] .. start[b, c] + size[b, c] - 1`` (indices of 64-bit words, least
    significant first) for c < count[b], each member of posterior ``post[b, c]``."""

    start: np.ndarray
    size: np.ndarray
    post: np.ndarray
    count: np.ndarray

    def table(self, k: int) -> torch.Tensor:
        """The posterior of every message, (B, 2^k) (k <= 20)."""
        check_enumerable(k, MAX_K)
        out = torch.zeros(len(self.count), 2**k, dtype=torch.float64)
        for b, n in enumerate(self.count):
            for a, L, p in zip(
                self.start[b, :n, 0], self.size[b, :n, 0], self.post[b, :n], strict=True
            ):
                out[b, int(a) : int(a) + int(L)] = float(p)
        return out


class _IntervalReceiver:
    """Block and bitwise MAP read off the classes (schemes/intervals.py), ties broken at
    random with generators seeded as :class:`MapDecoder`'s."""

    def __init__(self, scheme: PosteriorMatching, seed: int):
        self.scheme, self.k = scheme, scheme.spec.k
        self.block_gen = torch.Generator().manual_seed(seed)
        self.bitwise_gen = torch.Generator().manual_seed(seed + 1)

    def decode(self, states: torch.Tensor, rules=MAP_DECODERS) -> dict[str, torch.Tensor]:
        classes = self.scheme.received(states)
        B, K = len(classes.count), classes.start.shape[2]
        work, out = np.empty((B, 4, K), np.uint64), {}
        threads()
        if "ml" in rules:
            v = torch.rand(B, generator=self.block_gen, dtype=torch.float64).numpy()
            best = np.zeros((B, K), np.uint64)
            intervals.block_map(*classes, v, best, work)
            out["ml"] = torch.from_numpy(intervals.to_bits(best, self.k))
        if "ml_bitwise" in rules:
            sums = np.empty((B, self.k, 2))
            intervals.bit_marginals(*classes, sums, work)
            sums = torch.from_numpy(sums)
            out["ml_bitwise"] = decide_bits(sums[..., 0], sums[..., 1], self.bitwise_gen)
        return {name: out[name] for name in rules}


class _Receiver(MapDecoder):
    """MAP from the receiver's posterior (:meth:`PosteriorMatching.received`)."""

    def __init__(self, scheme: PosteriorMatching, seed: int):
        super().__init__(scheme.spec.k, seed, limit=MAX_K)
        self.scheme = scheme

    def log_likelihood(self, states: torch.Tensor) -> torch.Tensor:
        return self.rows_log_likelihood(states, slice(None))

    def rows_log_likelihood(self, states: torch.Tensor, rows: slice) -> torch.Tensor:
        post = self.scheme.received(states)[rows]  # the whole batch's, made once and kept
        return torch.log(post)  # a uniform prior: log posterior = log likelihood + const
