# @package _global_
# The rate-reward trade-off recipe: python train.py +experiment=tradeoff env=NAME [env.p=P]
#   code.rate=R code.min_reward=V
# The encoder is first fitted to a round code drawn from pi*_V (model.encoder_init=
# random_code: the best of init_draws by the union bound), then trains by greedy flips on the rounds' union-Bhattacharyya bound that also weigh
# the round's exact expected reward by lambda (model.encoder_loss=search, coder/bound.py);
# lambda follows the reward by dual ascent (model.lam_update=dual), and the control loss
# reads the actions actually played (model.control_on=played). The target is pi*_V of
# Theorem 2 at the requested level.
code:
  target: capacity
model:
  encoder_init: random_code
  encoder_loss: search
  search_messages: 32
  bound_gamma: 20.0
  decoder_steps: 4
  control_on: played
  lam: 1.0
  lam_update: dual
  dual_lr: 0.5
  lr_encoder: 3.0e-3
  lr_decoder: 3.0e-3
data:
  batch_size: 256
iterations: 600
val_every: 100
