# The main job. Until the Act2Comm training loop lands, it is the capacity study of the
# chosen environment: V*, C and a C(V) curve (Theorems 1-2), written as JSON and PNG.
defaults:
  - env: lucky_wheel
  - _self_

study:
  curve_points: 50
  solver: cvxpy   # or gradient (Lemma 2 inside Frank-Wolfe)
  output_dir: results/capacity

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
  job:
    chdir: false
