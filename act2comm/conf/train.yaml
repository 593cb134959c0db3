# Act2Comm training: python train.py +experiment=NAME [overrides]. Every setting with its
# type, default and allowed values: act2comm/config.py (TrainConfig, registered as
# train_schema); the groups below pick the environment and the Lightning trainer.
defaults:
  - train_schema
  - env: lucky_wheel
  - trainer: cpu      # cpu (TrainerConfig) | ddp (conf/trainer/ddp.yaml)
  - override hydra/job_logging: none  # the console's lines: NAME.log (runtime/run_folder.py)
  - _self_

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}-${pid:}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}-${pid:}
    subdir: ${hydra.job.num}
  help:
    app_name: train
    template: |-
      ${hydra.help.header}
      == Configuration groups ==
      Compose your configuration from those groups (group=option)

      ${help_groups:env,experiment,experiment/paper,trainer}

      == Config ==
      Override anything in the config (foo.bar=value)

      $CONFIG

      ${hydra.help.footer}
  job:
    chdir: false
