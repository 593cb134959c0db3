"""A trained coder's checkpoint file, read safely, and its slim form for the zoo.

Every checkpoint a user names is read with ``torch.load(weights_only=True)`` passed
explicitly, so ``TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD=1`` cannot make it run a pickle's code;
a checkpoint with non-finite weights or a stored config that is not a dict is refused before
anything is built from it.
"""

from __future__ import annotations

import pickle
import warnings
import zipfile
from pathlib import Path

import torch

from act2comm.config import upgrade
from act2comm.errors import Act2CommError


def read_checkpoint(path: str | Path) -> dict:
    """The checkpoint's contents (plain tensors and containers), or an ``Act2CommError``
    naming what is wrong with it."""
    path = Path(path)
    if not path.is_file():
        raise Act2CommError(f"ckpt_path: no such checkpoint {path}")
    try:
        with warnings.catch_warnings():  # torch warns about foreign pickles; we refuse them
            warnings.simplefilter("ignore")
            ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise Act2CommError(f"ckpt_path: {path} refused by the safe loader ({first})") from None
    except (RuntimeError, EOFError, OSError, zipfile.BadZipFile, ValueError, KeyError) as e:
        raise Act2CommError(f"ckpt_path: cannot read {path} ({type(e).__name__})") from None
    config = ckpt.get("hyper_parameters", {}).get("config") if isinstance(ckpt, dict) else None
    weights = ckpt.get("state_dict") if isinstance(ckpt, dict) else None
    if not isinstance(config, dict) or not isinstance(weights, dict) or "iteration" not in weights:
        raise Act2CommError(f"ckpt_path: {path} is not an act2comm checkpoint")
    bad = [k for k, v in weights.items() if torch.is_tensor(v) and not _finite(v)]
    if bad:
        raise Act2CommError(f"ckpt_path: {path} holds non-finite weights ({bad[0]})")
    return ckpt


def stored_config(ckpt: dict):
    """The run's typed config from a checkpoint's contents (of any age: one versioned
    :func:`~act2comm.config.upgrade` of the dict it stores)."""
    hparams = ckpt["hyper_parameters"]
    return upgrade(hparams["config"], hparams.get("config_version", 1))


TRAINING_ONLY = ("optimizer_states", "best_met")  # what only a resumed run reads


def resumable(ckpt: dict) -> bool:
    """Whether a checkpoint's contents can go on training: a slim (zoo) file cannot."""
    return "optimizer_states" in ckpt


def slim_checkpoint(source: str | Path, target: str | Path) -> None:
    """Write ``source`` to ``target`` without ``TRAINING_ONLY``: the weights, the stored
    config, the validation record and the callbacks' state stay, so evaluating it gives the
    same numbers; resuming it is refused (the zoo keeps what its results cite, not runs)."""
    ckpt = read_checkpoint(source)
    slim = {key: value for key, value in ckpt.items() if key not in TRAINING_ONLY}
    target = Path(target)
    part = target.with_name(target.name + ".part")
    torch.save(slim, part)
    part.replace(target)


def _finite(t: torch.Tensor) -> bool:
    return not t.is_floating_point() or bool(torch.isfinite(t).all())
