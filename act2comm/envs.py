"""The paper's three MDPs, exactly as App. E of the paper, behind one registry.

``make_env("catch_ball", p=0.2)`` builds a :class:`TabularMDP`; ``make_env("file",
path="my_mdp.npz")`` loads a user's MDP. New environments register with
:func:`register`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from omegaconf import OmegaConf

from act2comm.errors import Act2CommError
from act2comm.mdp import MDPError, TabularMDP, load_mdp

_REGISTRY: dict[str, Callable[..., TabularMDP]] = {}


def register(name: str):
    """Decorator adding an environment constructor to the registry."""

    def deco(fn: Callable[..., TabularMDP]) -> Callable[..., TabularMDP]:
        _REGISTRY[name] = fn
        return fn

    return deco


def env_names() -> list[str]:
    return sorted(_REGISTRY)


def make_env(name: str, **kwargs) -> TabularMDP:
    """Build a registered environment; unknown names or parameters raise MDPError.
    ``gym:ID`` is any gymnasium environment with a tabular model (:func:`gym_env`)."""
    if name.startswith("gym:"):
        name, kwargs = "gym", {"id": name[4:], **kwargs}
    if name not in _REGISTRY:
        raise MDPError(f"unknown environment {name!r} (known: {', '.join(env_names())})")
    try:
        return _REGISTRY[name](**kwargs)
    except TypeError as e:
        raise MDPError(f"bad parameters for environment {name!r}: {e}") from None


def _check_p(p: float) -> float:
    p = float(p)
    if not 0.0 <= p <= 1.0:
        raise MDPError(f"p must be a probability in [0, 1], got {p}")
    return p


@register("file")
def from_file(path: str) -> TabularMDP:
    """A user's MDP from ``.npz`` / ``.json`` / ``.yaml`` (see :func:`load_mdp`)."""
    return load_mdp(path)


@register("lucky_wheel")
def lucky_wheel(p: float = 0.2) -> TabularMDP:
    """Lucky Wheel (App. E): regions 0 -> 1 -> 2 -> 0 clockwise with rewards [5, -5, 0].

    Action 0 turns clockwise, 1 anti-clockwise; with probability p the pointer stays.
    The reward is that of the region the pointer is in, whatever the action.
    """
    p = _check_p(p)
    region_reward = np.array([5.0, -5.0, 0.0])
    T = np.zeros((3, 2, 3))
    for s in range(3):
        for x, step in enumerate((+1, -1)):
            T[s, x, s] += p
            T[s, x, (s + step) % 3] += 1.0 - p
    r = np.repeat(region_reward[:, None], 2, axis=1)
    return TabularMDP(
        T,
        r,
        initial_state=0,
        state_names=("region0", "region1", "region2"),
        action_names=("clockwise", "anticlockwise"),
        name=f"lucky_wheel(p={p:g})",
    )


@register("catch_ball")
def catch_ball(p: float = 0.2, reward: float = 5.0) -> TabularMDP:
    """Catch the Ball (App. E): 3x3 grid, state (board b, ball row y, ball column c).

    Index ``9b + 3y + c``; actions 0 = left, 1 = stay, 2 = right. A move succeeds with
    probability 1 - p, else the board stays; a move off the grid always fails. The ball
    falls one row per step; from y = 2 a new ball appears at y = 0 in a uniform column.
    Reward by state: +reward when y = 2 and b = c, -reward when y = 2 and b != c.
    """
    p = _check_p(p)
    T = np.zeros((27, 3, 27))
    r = np.zeros((27, 3))
    names, vectors = [], []
    for b in range(3):
        for y in range(3):
            for c in range(3):
                s = 9 * b + 3 * y + c
                names.append(f"b{b}y{y}c{c}")
                vectors.append((b, 3 * y + c))  # [board, ball] (App. D, vector states)
                if y == 2:
                    r[s, :] = reward if b == c else -reward
                balls = [(y + 1, c, 1.0)] if y < 2 else [(0, c2, 1 / 3) for c2 in range(3)]
                for x, move in enumerate((-1, 0, +1)):
                    target = b + move
                    boards = (
                        [(b, 1.0)]
                        if move == 0 or not 0 <= target < 3
                        else [(target, 1.0 - p), (b, p)]
                    )
                    for b2, pb in boards:
                        for y2, c2, pc in balls:
                            T[s, x, 9 * b2 + 3 * y2 + c2] += pb * pc
    return TabularMDP(
        T,
        r,
        initial_state=9 * 1 + 3 * 0 + 1,
        state_names=tuple(names),
        action_names=("left", "stay", "right"),
        name=f"catch_ball(p={p:g})",
        state_vectors=np.array(vectors),
    )


@register("random")
def random_mdp(
    n_states: int = 10, n_actions: int = 3, n_next: int | None = None, seed: int = 0
) -> TabularMDP:
    """A communicating random MDP for tests and benchmarks: each (s, x) row spreads Dirichlet
    mass over ``n_next`` random successors (all states when None); action 0 always reaches
    s + 1, so every state reaches every other. Rewards are standard normal."""
    if n_states < 1 or n_actions < 1 or (n_next is not None and n_next < 1):
        raise MDPError("random MDP sizes must be positive")
    rng = np.random.default_rng(seed)
    k = n_states if n_next is None else min(n_next, n_states)
    T = np.zeros((n_states, n_actions, n_states))
    for s in range(n_states):
        for x in range(n_actions):
            succ = rng.choice(n_states, size=k, replace=False)
            if x == 0 and (s + 1) % n_states not in succ:
                succ[0] = (s + 1) % n_states
            T[s, x, succ] = rng.dirichlet(np.ones(k))
    r = rng.normal(size=(n_states, n_actions))
    name = f"random({n_states}x{n_actions}, next={k}, seed={seed})"
    return TabularMDP(T, r, initial_state=int(rng.integers(n_states)), name=name)


ROBOT_BOMBS = ((1, 1), (1, 3), (2, 3), (3, 0))
ROBOT_GOODS = (3, 3)


@register("erratic_robot")
def erratic_robot(p: float = 0.2) -> TabularMDP:
    """Erratic Robot (App. E): 4x4 grid, state ``4 row + col``, start (0, 0).

    Actions 0 = left, 1 = right, 2 = up, 3 = down, 4 = stay. A move goes one cell and,
    with probability p, one more in the same direction; the border stops it. Reward by
    state: +5 on the goods cell (3, 3), -2 on a bomb. From the goods cell the next state
    is the start, whatever the action.
    """
    p = _check_p(p)
    size = 4
    moves = ((0, -1), (0, 1), (-1, 0), (1, 0), (0, 0))
    T = np.zeros((16, 5, 16))
    r = np.zeros((16, 5))

    def clip(v: int) -> int:
        return min(max(v, 0), size - 1)

    for row in range(size):
        for col in range(size):
            s = size * row + col
            if (row, col) in ROBOT_BOMBS:
                r[s, :] = -2.0
            if (row, col) == ROBOT_GOODS:
                r[s, :] = 5.0
                T[s, :, 0] = 1.0
                continue
            for x, (dr, dc) in enumerate(moves):
                one = (clip(row + dr), clip(col + dc))
                two = (clip(row + 2 * dr), clip(col + 2 * dc))
                T[s, x, size * one[0] + one[1]] += 1.0 - p
                T[s, x, size * two[0] + two[1]] += p
    return TabularMDP(
        T,
        r,
        initial_state=0,
        state_names=tuple(f"({i},{j})" for i in range(size) for j in range(size)),
        action_names=("left", "right", "up", "down", "stay"),
        name=f"erratic_robot(p={p:g})",
    )


@register("gym")
def gym_env(id: str, kwargs: dict | None = None, **more) -> TabularMDP:
    """A gymnasium environment with a tabular model (``env.unwrapped.P[s][a]`` = a list of
    ``(probability, next state, reward, terminated)``: FrozenLake, CliffWalking, Taxi) as an
    MDP. r(s, x) is the expected reward of the step. The theory needs a chain that never
    ends, so a terminal state (one that a ``terminated`` transition enters) restarts: every
    action there leads to the environment's initial-state distribution, with reward 0. The
    start state is the most likely initial state (the first of them on a tie); long-run
    quantities of a unichain do not depend on it. ``kwargs`` (or keyword arguments) go to
    ``gymnasium.make``."""
    try:
        import gymnasium
    except ImportError:
        raise MDPError("gym environments need gymnasium: pip install act2comm[gym]") from None
    options = {**(kwargs or {}), **more}
    try:
        env = gymnasium.make(id, **options).unwrapped
    except Exception as e:  # gymnasium raises many kinds for unknown ids and bad options
        raise MDPError(f"gymnasium cannot make {id!r}: {e}") from None
    model = getattr(env, "P", None)
    S, X = getattr(env.observation_space, "n", None), getattr(env.action_space, "n", None)
    if not isinstance(model, dict) or S is None or X is None:
        raise MDPError(f"{id} has no tabular model (env.unwrapped.P over Discrete spaces)")
    start = _gym_start(env, S)
    T, r, terminal = np.zeros((S, X, S)), np.zeros((S, X)), set()
    for s in range(S):
        for x in range(X):
            for prob, s2, reward, done in model[s][x]:
                T[s, x, int(s2)] += prob
                r[s, x] += prob * reward
                if done:
                    terminal.add(int(s2))
    for s in terminal:  # restart: the chain never ends
        T[s], r[s] = start, 0.0
    suffix = ", ".join(f"{k}={v}" for k, v in sorted(options.items()))
    return TabularMDP(
        T,
        r,
        initial_state=int(np.argmax(start)),
        name=f"gym:{id}" + (f"({suffix})" if suffix else ""),
    )


def _gym_start(env, n_states: int) -> np.ndarray:
    """The initial-state distribution: ``initial_state_distrib`` where the env has one (the
    toy-text environments do), else the empirical law of 1000 seeded resets."""
    isd = getattr(env, "initial_state_distrib", None)
    if isd is not None:
        return np.asarray(isd, dtype=float) / np.sum(isd)
    counts = np.bincount([env.reset(seed=i)[0] for i in range(1000)], minlength=n_states)
    return counts / counts.sum()


def env_from_config(cfg) -> TabularMDP:
    """Build an MDP from a Hydra ``env`` group: ``name`` plus the constructor's parameters."""
    params = {k: v for k, v in dict(cfg).items() if k != "name"}
    if "name" not in cfg:
        raise MDPError("the env config needs a name")
    return make_env(str(cfg["name"]), **params)


SMALL_MDP_STATES = 4  # the mu = 6 search's flip gains cost 4^mu |S|^2 per step: <= 2^16 here


def small_mdp(env, if_small, otherwise):
    """``${small_mdp:${env},A,B}``: A where the run's MDP has at most ``SMALL_MDP_STATES``
    states, else B (the trade-off recipe's block size and codes per start state)."""
    mdp = _config_mdp(env)
    return if_small if mdp is not None and mdp.n_states <= SMALL_MDP_STATES else otherwise


MANY_ACTIONS = 10  # above this, the recipe's fit takes twice the steps


def many_actions(env, if_many, otherwise):
    """``${many_actions:${env},A,B}``: A where the run's MDP has more than ``MANY_ACTIONS``
    actions, else B (the trade-off recipe's fit steps: at 20 actions 1000 steps reproduced
    98.7% of a code's entries, 2000 every sampled one)."""
    mdp = _config_mdp(env)
    return if_many if mdp is not None and mdp.n_actions > MANY_ACTIONS else otherwise


MANY_STATES = 128  # above this, the chained experiment's blocks are 2 bits


def many_states(env, if_many, otherwise):
    """``${many_states:${env},A,B}``: A where the run's MDP has more than ``MANY_STATES``
    states, else B (the chained experiment's block size: one evaluation of the chained
    search's gains took 0.55 s at 64 states and mu = 3, 4 s at 256, and 0.06 s at 256 and
    mu = 2, where the search ended in 27 s)."""
    mdp = _config_mdp(env)
    return if_many if mdp is not None and mdp.n_states > MANY_STATES else otherwise


def _config_mdp(env) -> TabularMDP | None:
    """The MDP of a run's ``env`` config for the resolvers above; None for a bad env
    (building the run's problem says what is wrong with it)."""
    try:
        return env_from_config(OmegaConf.to_container(env, resolve=True))
    except Act2CommError:
        return None


OmegaConf.register_new_resolver("small_mdp", small_mdp, replace=True)
OmegaConf.register_new_resolver("many_actions", many_actions, replace=True)
OmegaConf.register_new_resolver("many_states", many_states, replace=True)
