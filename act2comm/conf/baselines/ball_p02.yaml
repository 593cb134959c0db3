# @package _global_
# The baselines over the reward range, no training: python evaluate.py -m +baselines=ball_p02
# (make baselines runs all four settings). Random code and posterior matching at
# R = 1/2 ... 1/5 and four reward levels V, bitwise MAP, into results/baselines/catch_ball_p0.2/N/.
defaults:
  - override /env: catch_ball

env:
  p: 0.2
code:
  target: capacity
n_messages: 1000
target_errors: 100     # the high-BER points stop early
decoder: ml_bitwise
threads: 1

hydra:
  output_subdir: null  # only evaluation.json in each job folder
  sweep:
    dir: results/baselines/catch_ball_p0.2
    subdir: ${hydra.job.num}
  sweeper:
    params:
      scheme: random_code,posterior_matching
      code.rate: 1/2,1/3,1/4,1/5
      code.min_reward: 0.6,0.8,1.0,1.2
