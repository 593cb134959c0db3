"""Fixtures shared by the test files; the helpers behind them are in :mod:`tests.helpers`."""

import pytest

from tests.helpers.runs import tiny_checkpoint


@pytest.fixture(scope="session")
def wheel_checkpoint(tmp_path_factory):
    """last.ckpt of the wheel trained for 2 iterations at a tiny size (TINY_TRAINING), once
    per session; tests read it and never write into its run folder."""
    return tiny_checkpoint(tmp_path_factory.mktemp("wheel"))
