# @package _global_
# The trade-off recipe (experiment/tradeoff.yaml) at catch_ball, p = 0.2, R = 1/4, V = 0.8; the
# paper's literal settings: +experiment=paper/ball_p02.
defaults:
  - tradeoff
  - override /env: catch_ball
env:
  p: 0.2
code:
  rate: 1/4
  min_reward: 0.8
