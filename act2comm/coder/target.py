"""The target policy pi that the coder's action frequencies should match (Sec. 5, code.target).

``optimal``: an optimal deterministic policy (the default); ``capacity``: pi*_V of Theorem 2
for ``code.min_reward = V`` (the unconstrained capacity-achieving policy without V); or a
file (.npy, .json, .yaml) holding an (S, X) matrix, e.g. the paper's
pi_bar = [[.7, .3], [.3, .7], [.7, .3]] for the wheel; an inline nested list works too.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from act2comm.config import REWARD_SLACK
from act2comm.errors import Act2CommError, ConfigError
from act2comm.mdp import MDPError, TabularMDP, load_yaml
from act2comm.theory import capacity, solve_optimum


def target_policy(mdp: TabularMDP, target, min_reward: float | None = None) -> np.ndarray:
    if isinstance(target, str) and target == "optimal":
        return np.eye(mdp.n_actions)[solve_optimum(mdp).policy]
    if isinstance(target, str) and target == "capacity":
        return capacity(mdp, min_reward).policy
    matrix = _read_matrix(target) if isinstance(target, str) else target
    try:
        return mdp.policy_matrix(np.asarray(matrix))
    except (MDPError, ValueError, TypeError) as e:
        raise ConfigError(f"code.target: {e}") from None


def _read_matrix(path: str):
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"code.target must be optimal, capacity or a policy file; no file {path}")
    try:
        if p.suffix == ".npy":
            return np.load(p, allow_pickle=False)
        if p.suffix == ".json":
            return json.loads(p.read_text())
        return load_yaml(p.read_text(), path)
    except Act2CommError as e:  # YAML that does not parse, or uses aliases
        raise ConfigError(f"code.target: {e}") from None
    except (OSError, ValueError, UnicodeDecodeError) as e:
        raise ConfigError(f"code.target: cannot read {path} ({type(e).__name__})") from None


def aimed_level(mdp, level: float, aim: float | None = None) -> float:
    """The reward the code search aims at for a level V: V + ``aim``, by default V +
    REWARD_SLACK / 2 (the fit and the flips may lose a little), at most a quarter of the way
    from V to V* (on FrozenLake 8x8, V* = 0.0105, V + 0.01 is out of reach, and a search aimed
    there only raised the reward). Near V* that quarter still costs much of C(V): at FrozenLake
    8x8, V = 0.0073, codes drawn from pi* at the aimed 0.0081 had 1.5x the BER of those drawn
    at V (docs/large_mdps.md), so a code the encoder plays exactly may aim at V itself."""
    if aim is not None:
        return level + aim
    return level + min(REWARD_SLACK / 2, (solve_optimum(mdp).value - level) / 4)
