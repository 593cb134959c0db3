"""The memory a training run will take, counted before anything is allocated
(training/memory.py)."""

import pytest
import torch

from act2comm.coder.build import problem_from_config
from act2comm.config import validate
from act2comm.envs import make_env
from act2comm.errors import ConfigError
from act2comm.mdp import save_mdp
from act2comm.training import memory


def _run(tmp_path, n_next, **settings):
    path = tmp_path / f"mdp{n_next}.npz"
    save_mdp(make_env("random", n_states=120, n_actions=3, n_next=n_next, seed=0), path)
    config = validate(
        {
            "env": {"name": "file", "path": str(path)},
            "code": {"k": 6, "mu": 3, "rate": "1/3"},
            "model": {
                "loss": {"encoder": "search"},
                "search": {"messages": 4},
                "init": {"code": "random_code", "search": 10},
                "net": {"decoder_input": "pairs"},
            },
            **settings,
        }
    )
    return problem_from_config(config.env, config.code), config


def test_the_search_and_the_pairs_decoder_are_counted_on_the_support(tmp_path):
    sparse, dense = (memory.run_bytes(*_run(tmp_path, k)) for k in (2, None))
    assert set(sparse) == {"batch", "networks", "search loss", "code search"}
    assert sparse["batch"] == dense["batch"]
    for part in ("networks", "search loss", "code search"):
        assert 5 * sparse[part] < dense[part], part  # 6 of 120 successors a state


def test_a_run_that_will_not_fit_is_refused_with_its_parts(tmp_path, monkeypatch):
    problem, config = _run(tmp_path, 2)
    parts = memory.run_bytes(problem, config)
    monkeypatch.setattr(memory, "available_memory", lambda gpu=False: sum(parts.values()) - 1)
    with pytest.raises(ConfigError, match=r"needs about .* \(batch .*search loss.*lower data"):
        memory.check_memory(problem, config)


def test_a_run_says_what_the_process_holds_beside_its_parts():
    """The parts come on top of the process itself (torch and the package, loaded): its
    resident memory now, more than torch alone takes."""
    import sys

    assert "torch" in sys.modules
    assert memory.resident_bytes() > 100 * 2**20


def test_a_chained_search_is_counted_on_the_support_and_named_when_largest(tmp_path, monkeypatch):
    settings = {
        "model": {
            "init": {"code": "random_code", "search": 10, "chain": True},
            "net": {"previous_block": True, "feedback": False},
            "tail": {"encoder_iterations": 0},
        }
    }
    parts = {k: memory.run_bytes(*_run(tmp_path, k, **settings)) for k in (2, None)}
    assert 5 * parts[2]["chained code search"] < parts[None]["chained code search"]
    from act2comm.coder.chained import chain_bytes
    from act2comm.coder.support import Edges

    G = Edges.of(torch.tensor(_run(tmp_path, 2)[0].mdp.T))
    one, two = (chain_bytes(8, 9, G, m) for m in (1, 2))  # V times the keys, a round more
    assert 8 * one < two < 12 * one
    problem, config = _run(tmp_path, None, **settings)
    monkeypatch.setattr(memory, "run_bytes", lambda p, c: {"batch": 1, "chained code search": 9})
    monkeypatch.setattr(memory, "available_memory", lambda gpu=False: 5)
    with pytest.raises(ConfigError, match="chained code search is largest, lower code.mu"):
        memory.check_memory(problem, config)
