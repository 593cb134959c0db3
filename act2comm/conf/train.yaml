# Act2Comm training: python train.py +experiment=NAME [overrides]. Every setting with its
# type, default and allowed values: act2comm/config.py (TrainConfig, registered as
# train_schema); the groups below pick the environment and the Lightning trainer.
defaults:
  - train_schema
  - env: lucky_wheel
  - trainer: cpu      # cpu (TrainerConfig) | ddp (conf/trainer/ddp.yaml)
  - _self_

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}-${pid:}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}-${pid:}
    subdir: ${hydra.job.num}
  job:
    chdir: false
