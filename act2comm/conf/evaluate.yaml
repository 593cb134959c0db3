# Evaluation: python evaluate.py ckpt_path=PATH [overrides]            (a trained checkpoint)
#         or: python evaluate.py scheme=random_code env=catch_ball env.p=0 code.k=12 \
#                 code.rate=1/3 code.target=capacity code.min_reward=1.5   (no checkpoint)
# env and code are used by scheme=random_code and scheme=posterior_matching; a checkpoint
# carries its own. Every setting with its type, default and allowed values:
# act2comm/config.py (EvaluateConfig, registered as evaluate_schema).
defaults:
  - evaluate_schema
  - env: lucky_wheel
  - override hydra/job_logging: none  # the console's lines: NAME.log (runtime/run_folder.py)
  - _self_

hydra:
  run:
    dir: outputs/eval/${now:%Y-%m-%d}/${now:%H-%M-%S}-${pid:}
  help:
    app_name: evaluate
    template: |-
      ${hydra.help.header}
      == Configuration groups ==
      Compose your configuration from those groups (group=option)

      ${help_groups:env,baselines}

      == Config ==
      Override anything in the config (foo.bar=value)

      $CONFIG

      ${hydra.help.footer}
  job:
    chdir: false
