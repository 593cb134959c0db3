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
ckpt_path: null       # resume from a checkpoint, e.g. outputs/.../checkpoints/last.ckpt

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
