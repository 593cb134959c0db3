"""act2comm: communication through actions in Markov decision processes.

The reference implementation of "Actions Speak Louder Than Words: Rate-Reward Trade-off in
Markov Decision Processes" (ICLR 2025). Where each part of the paper lives:

* ``act2comm.mdp``     -- finite MDPs (Sec. 3), policies, Cesaro-limit state distributions
* ``act2comm.envs``    -- Lucky Wheel, Catch the Ball, Erratic Robot (App. E), user MDPs
* ``act2comm.channel`` -- the extended action-state (EAS) channel, batched in torch (Sec. 5)
* ``act2comm.config``  -- every setting's type, default and allowed values
* ``act2comm.theory``  -- the average-reward optimum V* and C(V) (Sec. 4, Theorems 1-2)
* ``act2comm.coder``   -- encoder, quantizer, decoder, critic, f_hat (Sec. 5, App. D-E)
* ``act2comm.schemes`` -- the trained coder, the random code and posterior matching as
  schemes, exact MAP decoding, and the plug-in Transmitter and Receiver
* ``act2comm.training`` -- Algorithm 1 as a LightningModule, the data, Lookahead, metrics
* ``act2comm.evaluation`` -- the evaluation loop, intervals, reports
* ``act2comm.viz``, ``act2comm.zoo`` -- figures; the committed results and their re-runs
* ``act2comm.bench`` -- the benchmarks
* ``act2comm.apps``, ``act2comm.cli`` -- the commands of the ``act2comm`` program
* ``act2comm.runtime`` -- threads, allocator and atomic outputs of the process
"""

from act2comm.envs import env_names, make_env
from act2comm.mdp import MDPError, TabularMDP, load_mdp, save_mdp
from act2comm.theory import capacity, capacity_curve, solve_optimum

__version__ = "0.1.0"


_LAZY = {  # the plug-in API and its schemes load torch only when asked for
    "Transmitter": "act2comm.schemes.plugin",
    "Receiver": "act2comm.schemes.plugin",
    "NeuralScheme": "act2comm.schemes.neural",
    "RandomCode": "act2comm.schemes.random_code",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'act2comm' has no attribute {name!r}")


__all__ = [
    "MDPError",
    "NeuralScheme",
    "RandomCode",
    "Receiver",
    "TabularMDP",
    "Transmitter",
    "capacity",
    "capacity_curve",
    "env_names",
    "load_mdp",
    "make_env",
    "save_mdp",
    "solve_optimum",
]
