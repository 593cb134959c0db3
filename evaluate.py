"""Evaluate a checkpoint or a baseline scheme: ``python evaluate.py ckpt_path=PATH`` or
``python evaluate.py scheme=random_code env=... code.k=...`` (Hydra, conf/evaluate.yaml).
The same app is the console script ``act2comm-evaluate`` (act2comm/apps/evaluate.py)."""

from act2comm.apps.evaluate import run

if __name__ == "__main__":
    run()
