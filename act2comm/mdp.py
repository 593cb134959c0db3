"""Finite MDPs ``(S, X, T, r)`` (paper, Sec. 3) and what a stationary policy does to them.

Notation (paper, Sec. 3): ``S`` states, ``X`` actions, ``T[s, x, s'] = T(s'|s, x)`` the
transition kernel, ``r[s, x]`` the reward, ``s_0`` the initial state. A stationary policy
``pi`` is an ``(S, X)`` row-stochastic matrix, ``pi[s, x] = pi(x|s)``.

The paper assumes every deterministic policy is unichain; two of its own environments are
not. Nothing here assumes it: a policy's long-run state distribution is the
Cesaro limit of the chain started in ``s_0``, computed from the chain's closed classes.
"""

from __future__ import annotations

import json
import math
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from scipy.sparse.csgraph import connected_components

from act2comm.errors import Act2CommError

ROW_SUM_TOL = 1e-9


class MDPError(Act2CommError):
    """An MDP or policy that is malformed; the message names the offending entry."""


class NonCommunicatingWarning(UserWarning):
    """The MDP is not communicating, so the optimum and C(V) may depend on the start state."""


@dataclass(frozen=True, eq=False)
class TabularMDP:
    """A finite MDP with kernel ``T[s, x, s']``, reward ``r[s, x]`` and initial state.

    Validated on construction: shapes agree, values are finite, probabilities are
    non-negative and every row ``T[s, x, :]`` sums to 1 within ``1e-9``.
    """

    T: np.ndarray
    r: np.ndarray
    initial_state: int = 0
    state_names: tuple[str, ...] | None = None
    action_names: tuple[str, ...] | None = None
    name: str = field(default="mdp")
    state_vectors: np.ndarray | None = None  # (S, d) vector representation of states, if any

    # pragma: no mutate start (validation: tests/test_mdp.py and tests/test_bad_inputs.py)
    def __post_init__(self) -> None:
        T = _as_float_array(self.T, "T")
        r = _as_float_array(self.r, "r")
        if T.ndim != 3 or T.shape[0] != T.shape[2] or T.shape[0] == 0 or T.shape[1] == 0:
            raise MDPError(f"T must have shape (S, X, S) with S, X >= 1, got {T.shape}")
        S, X, _ = T.shape
        if r.shape != (S, X):
            raise MDPError(f"r must have shape (S, X) = ({S}, {X}) to match T, got {r.shape}")
        _check_finite(T, "T")
        _check_finite(r, "r")
        neg = np.argwhere(T < 0)
        if len(neg):
            s, x, s2 = neg[0]
            raise MDPError(
                f"T[{s}, {x}, {s2}] = {T[s, x, s2]:g} is negative, at (s, x) = ({s}, {x})"
            )
        sums = T.sum(axis=2)
        bad = np.argwhere(np.abs(sums - 1.0) > ROW_SUM_TOL)
        if len(bad):
            s, x = bad[0]
            raise MDPError(
                f"row T[{s}, {x}, :] sums to {sums[s, x]:.12g}, not 1, at (s, x) = ({s}, {x})"
            )
        init = self.initial_state
        if isinstance(init, float | np.floating) and float(init).is_integer():
            init = int(init)
        if not isinstance(init, int | np.integer) or isinstance(init, bool) or not 0 <= init < S:
            raise MDPError(f"initial_state must be an integer state in [0, {S}), got {init!r}")
        for names, size, what in ((self.state_names, S, "state"), (self.action_names, X, "action")):
            if names is not None and len(names) != size:
                raise MDPError(f"{len(names)} {what} names given for {size} {what}s")
        if self.state_vectors is not None:
            vec = _as_float_array(self.state_vectors, "state_vectors")
            if vec.ndim != 2 or vec.shape[0] != S:
                raise MDPError(f"state_vectors must have shape (S, d) with S = {S}")
            object.__setattr__(self, "state_vectors", vec)
        T.setflags(write=False)
        r.setflags(write=False)
        object.__setattr__(self, "T", T)
        object.__setattr__(self, "r", r)
        object.__setattr__(self, "initial_state", int(init))
        for attr in ("state_names", "action_names"):
            names = getattr(self, attr)
            if names is not None:
                object.__setattr__(self, attr, tuple(str(n) for n in names))

    @property
    def n_states(self) -> int:
        return self.T.shape[0]

    @property
    def n_actions(self) -> int:
        return self.T.shape[1]

    def __repr__(self) -> str:
        return f"TabularMDP({self.name!r}, S={self.n_states}, X={self.n_actions})"

    # pragma: no mutate end
    # --- policies -------------------------------------------------------------------------

    def policy_matrix(self, policy: np.ndarray) -> np.ndarray:
        """Validate a stationary policy; a length-S integer vector is a deterministic one."""
        try:
            p = np.asarray(policy)
        except (TypeError, ValueError):  # ragged: refused by name, as every float array is
            p = _as_float_array(policy, "policy")
        S, X = self.n_states, self.n_actions
        if p.ndim == 1 and p.shape == (S,) and np.issubdtype(p.dtype, np.integer):
            if p.min() < 0 or p.max() >= X:
                raise MDPError(f"deterministic policy has an action outside [0, {X})")
            return np.eye(X)[p]
        p = _as_float_array(p, "policy")
        if p.shape != (S, X):
            raise MDPError(f"policy must have shape (S, X) = ({S}, {X}), got {p.shape}")
        _check_finite(p, "policy")
        if (p < 0).any():
            s = int(np.argwhere(p < 0)[0][0])
            raise MDPError(f"policy row {s} has a negative probability")
        sums = p.sum(axis=1)
        bad = np.flatnonzero(np.abs(sums - 1.0) > ROW_SUM_TOL)
        if len(bad):
            raise MDPError(f"policy row {bad[0]} sums to {sums[bad[0]]:.12g}, not 1")
        return p

    def chain(self, policy: np.ndarray) -> np.ndarray:
        """State-transition matrix ``P[s, s'] = sum_x pi(x|s) T(s'|s, x)`` of a policy."""
        return np.einsum("sx,sxt->st", self.policy_matrix(policy), self.T)

    def state_distribution(self, policy: np.ndarray) -> np.ndarray:
        """Long-run state distribution rho_pi from s_0: the Cesaro limit of the chain."""
        return cesaro_limit(self.chain(policy), self.initial_state)

    def occupation_measure(self, policy: np.ndarray) -> np.ndarray:
        """w_pi(s, x) = rho_pi(s) pi(x|s) (paper, Sec. 4)."""
        p = self.policy_matrix(policy)
        return cesaro_limit(np.einsum("sx,sxt->st", p, self.T), self.initial_state)[:, None] * p

    def average_reward(self, policy: np.ndarray) -> float:
        """Long-run average reward G_pi = sum_{s,x} w_pi(s,x) r(s,x) (eq. (2-2), App. B)."""
        return float((self.occupation_measure(policy) * self.r).sum())

    def burn_in_messages(self, policy: np.ndarray, n: int, tol: float = 1e-3) -> int:
        """Messages of n steps a slot sends before it is counted, so that what is counted is
        the long-run regime: enough steps that the lazy chain (I + P_pi) / 2 of the policy,
        started in s_0, is within ``tol`` in total variation of its long-run distribution (the
        lazy chain mixes for periodic chains too, and no faster than P_pi itself), and at
        least one message."""
        policy = np.asarray(policy, dtype=float)  # a checkpoint keeps pi in float32
        policy = policy / policy.sum(axis=1, keepdims=True)
        P = self.chain(policy)
        lazy, rho = 0.5 * (P + np.eye(len(P))), self.state_distribution(policy)
        x, steps = np.eye(len(P))[self.initial_state], 0
        while 0.5 * np.abs(x - rho).sum() > tol and steps < 100 * len(P) * n:
            x, steps = x @ lazy, steps + 1
        return max(1, math.ceil(steps / n))

    # --- structure ------------------------------------------------------------------------

    def reachable_states(self) -> np.ndarray:
        """(S,) bool: the states some policy reaches from s_0 with positive probability."""
        edges = self.T.max(axis=1) > 0
        reached = np.zeros(self.n_states, dtype=bool)
        frontier = np.zeros(self.n_states, dtype=bool)
        frontier[self.initial_state] = True
        while frontier.any():
            reached |= frontier
            frontier = edges[frontier].any(axis=0) & ~reached
        return reached

    def is_communicating(self) -> bool:
        """Every state reachable from every other under some policy."""
        n_scc, _ = connected_components(self.T.max(axis=1) > 0, directed=True, connection="strong")
        return n_scc == 1

    def check_communicating(self) -> bool:
        """Warn (NonCommunicatingWarning) when the MDP is not communicating."""
        ok = self.is_communicating()
        if not ok:
            warnings.warn(
                f"{self.name}: the MDP is not communicating (some state cannot be reached from "
                "another under any policy); the optimum and C(V) are computed over the "
                "occupation measures of the states reachable from the initial state",
                NonCommunicatingWarning,
                stacklevel=2,
            )
        return ok


def cesaro_limit(P: np.ndarray, start: int) -> np.ndarray:
    """Row ``start`` of the Cesaro limit ``lim 1/N sum_t P^t`` of a finite Markov chain.

    Exact for any chain (periodic, several closed classes, transient states): the limit is
    ``sum_C a_C rho_C`` over the closed classes C, with ``a_C`` the probability of absorption
    into C from ``start`` and ``rho_C`` the unique stationary distribution on C.
    """
    S = P.shape[0]
    edges = P > 0
    _, label = connected_components(edges, directed=True, connection="strong")
    closed = [
        members
        for c in np.unique(label)
        if not edges[np.ix_(members := np.flatnonzero(label == c), label != c)].any()
    ]
    in_closed = np.zeros(S, dtype=bool)
    for members in closed:
        in_closed[members] = True
    transient = np.flatnonzero(~in_closed)
    rho = np.zeros(S)
    for members in closed:
        if in_closed[start]:
            weight = float(start in members)
        else:
            # absorption probabilities h = (I - Q)^-1 P[transient, C] 1
            Q = P[np.ix_(transient, transient)]
            b = P[np.ix_(transient, members)].sum(axis=1)
            h = np.linalg.solve(np.eye(len(transient)) - Q, b)
            weight = float(h[np.searchsorted(transient, start)])
        if weight > 0:
            rho[members] += weight * _stationary(P[np.ix_(members, members)])
    return rho / rho.sum()


def _stationary(P: np.ndarray) -> np.ndarray:
    """Unique stationary distribution of an irreducible stochastic matrix."""
    n = P.shape[0]
    A = np.vstack([P.T - np.eye(n), np.ones((1, n))])
    b = np.zeros(n + 1)
    b[-1] = 1.0
    rho = np.linalg.lstsq(A, b, rcond=None)[0]
    rho = np.clip(rho, 0.0, None)
    return rho / rho.sum()


# --- files ----------------------------------------------------------------------------------
# pragma: no mutate block (make mutants mutates the Markov-chain functions above)


def load_mdp(path: str | Path) -> TabularMDP:
    """Load a user's MDP from ``.npz`` (arrays T, r, optional initial_state, state_names,
    action_names) or ``.json`` / ``.yaml`` / ``.yml`` (the same keys as nested lists)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in {".npz", ".json", ".yaml", ".yml"}:
        raise MDPError(f"{path}: unknown MDP file type {suffix!r} (use .npz, .json or .yaml)")
    try:
        if suffix == ".npz":
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        else:
            text = path.read_text()
            if suffix == ".json":
                data = json.loads(text)
            else:
                data = load_yaml(text, str(path))
    except FileNotFoundError:
        raise MDPError(f"{path}: no such file") from None
    except (OSError, ValueError, UnicodeDecodeError) as e:  # includes JSON and zip errors
        raise MDPError(f"{path}: cannot read MDP file ({type(e).__name__}: {e})") from None
    except Act2CommError as e:  # YAML that does not parse, or uses aliases
        raise MDPError(str(e)) from None
    if not isinstance(data, dict):
        raise MDPError(f"{path}: expected a mapping with keys T and r")
    missing = [k for k in ("T", "r") if k not in data]
    if missing:
        raise MDPError(f"{path}: missing key(s) {', '.join(missing)}")
    unknown = set(data) - {"T", "r", "initial_state", "state_names", "action_names"}
    if unknown:
        raise MDPError(f"{path}: unknown key(s) {', '.join(sorted(unknown))}")
    init = data.get("initial_state", 0)
    if isinstance(init, np.ndarray):
        if init.shape != ():
            raise MDPError(f"{path}: initial_state must be a single integer")
        init = init.item()

    def names(key):
        v = data.get(key)
        if v is None:
            return None
        v = v.tolist() if isinstance(v, np.ndarray) else v
        if not isinstance(v, list | tuple) or not all(isinstance(n, str | int) for n in v):
            raise MDPError(f"{path}: {key} must be a flat list of names")
        return tuple(v)

    try:
        return TabularMDP(
            T=data["T"],
            r=data["r"],
            initial_state=init,
            state_names=names("state_names"),
            action_names=names("action_names"),
            name=path.stem,
        )
    except MDPError as e:
        raise MDPError(f"{path}: {e}") from None


def save_mdp(mdp: TabularMDP, path: str | Path) -> None:
    """Write an MDP as ``.npz`` (the format ``load_mdp`` reads back)."""
    extra = {}
    if mdp.state_names is not None:
        extra["state_names"] = np.array(mdp.state_names)
    if mdp.action_names is not None:
        extra["action_names"] = np.array(mdp.action_names)
    np.savez(path, T=mdp.T, r=mdp.r, initial_state=mdp.initial_state, **extra)


def _as_float_array(a, what: str) -> np.ndarray:
    """``a`` as floats if it holds only real numbers: strings, booleans, complex numbers and
    ragged nesting are refused, not converted."""
    try:
        raw = np.asarray(a)
    except (TypeError, ValueError):
        raise MDPError(f"{what} is not a numeric array (ragged or non-numeric entries)") from None
    if raw.dtype.kind not in "iuf":
        kinds = {"b": "booleans", "c": "complex numbers", "U": "strings", "S": "strings"}
        found = kinds.get(raw.dtype.kind, "ragged or non-numeric entries")
        raise MDPError(f"{what} must hold real numbers, got {found}")
    return raw.astype(float)


def _check_finite(a: np.ndarray, what: str) -> None:
    bad = np.argwhere(~np.isfinite(a))
    if len(bad):
        idx = tuple(int(i) for i in bad[0])
        at = f" at (s, x) = {idx[:2]}" if a.ndim >= 2 else ""
        raise MDPError(f"{what}[{', '.join(map(str, idx))}] is not finite{at}")


def slug(name: str) -> str:
    """A file-name form of an MDP name: ``catch_ball(p=0.2)`` -> ``catch_ball_p0.2``."""
    return re.sub(r"[^A-Za-z0-9_.]+", "_", name.replace("=", "")).strip("_")


class _NoAliasLoader(yaml.SafeLoader):
    """YAML without anchors and aliases: a few hundred bytes of nested aliases expand to
    gigabytes (the "billion laughs"), and no MDP or policy file needs them."""

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise yaml.composer.ComposerError(
                None, None, "aliases (*name) are not allowed", event.start_mark
            )
        return super().compose_node(parent, index)


def load_yaml(text: str, what: str):
    """A YAML document without aliases; ``Act2CommError`` naming ``what`` if it is not one."""
    try:
        return yaml.load(text, Loader=_NoAliasLoader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise Act2CommError(f"{what}: cannot parse YAML ({first})") from None
