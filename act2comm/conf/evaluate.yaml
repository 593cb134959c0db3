# Evaluation: python evaluate.py ckpt_path=PATH [overrides]            (a trained checkpoint)
#         or: python evaluate.py scheme=random_code env=catch_ball env.p=0 code.k=12 \
#                 code.rate=1/3 code.target=capacity code.min_reward=1.5   (no checkpoint)
# env and code are used by scheme=random_code and scheme=posterior_matching; a checkpoint
# carries its own.
defaults:
  - env: lucky_wheel
  - code: default
  - _self_

scheme: act2comm      # act2comm (needs ckpt_path) | random_code | posterior_matching
ckpt_path: null
n_messages: 100000
batch_size: 4096       # at most this many independent slots, each sending back to back
mode: continuous       # continuous | reset (every message from the initial state)
burn_in: null          # messages per slot sent before counting (null: the target policy's
                       # mixing time from the initial state, at least 1; 0 in reset mode)
target_errors: null    # set: send until this many errors (target_unit) or max_messages
target_unit: bit       # bit | block: what target_errors counts
max_messages: null     # the limit with target_errors (null: n_messages)
progress: null         # a progress bar (null: when stderr is a terminal)
threads: null          # torch threads (null: the cores this process may use)
decoder: null          # neural | ml | ml_bitwise; null: neural for act2comm, ml for random_code
seed: 0
order: posterior       # posterior_matching: lay messages out by posterior (ties by index) | index
output: ${hydra:runtime.output_dir}/evaluation.json

hydra:
  run:
    dir: outputs/eval/${now:%Y-%m-%d}/${now:%H-%M-%S}-${pid:}
  job:
    chdir: false
