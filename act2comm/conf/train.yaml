# Act2Comm training: python train.py +experiment=NAME [overrides]
defaults:
  - env: lucky_wheel
  - code: default
  - model: act2comm
  - data: default
  - trainer: cpu
  - logger: tensorboard
  - callbacks: default
  - _self_

seed: 0
iterations: 1000      # training budget in Act2Comm iterations (s_in + 3 optimizer steps each)
val_every: 100        # iterations between validations (and checkpoints)
ckpt_path: null       # resume: python train.py ckpt_path=RUN/checkpoints/last.ckpt [iterations=N]
checkpoint_minutes: 10  # also save last.ckpt every this many minutes of wall time (null: never)

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}-${pid:}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}-${pid:}
    subdir: ${hydra.job.num}
  job:
    chdir: false
