"""What the tests share: :mod:`~tests.helpers.mdps` (an MDP generator and an independent V*
solver), :mod:`~tests.helpers.runs` (training and the command line, in this process or as a
user runs it), and the scripts the tests launch: ``ddp_check.py``, ``entry_driver.py`` and
``killed_at.py``."""
