# @package _global_
# The trade-off recipe (experiment/tradeoff.yaml) at catch_ball, p = 0.0, R = 1/5, V = 1.5; the
# paper's literal settings: +experiment=paper/ball_p0.
defaults:
  - tradeoff
  - override /env: catch_ball
env:
  p: 0.0
code:
  rate: 1/5
  min_reward: 1.5
