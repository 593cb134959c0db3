"""Train Act2Comm: ``python train.py +experiment=ball_p02 [overrides]`` (Hydra, conf/train.yaml);
resume a run with ``python train.py ckpt_path=RUN/checkpoints/last.ckpt [iterations=N]``.
The same app is the console script ``act2comm-train`` (act2comm/apps/train.py)."""

from act2comm.apps.train import run

if __name__ == "__main__":
    run()
