# @package _global_
# The rate-reward trade-off recipe: python train.py +experiment=tradeoff env=NAME [env.p=P]
#   code.rate=R code.min_reward=V
# What each setting does and the measurements behind it: docs/tradeoff.md. In short: the
# encoder is fitted to a searched round code drawn from pi*_V, trained on by greedy flips of
# the union bound with lambda on the reward by dual ascent, then the decoder trains alone.
code:
  target: capacity
  mu: ${small_mdp:${env},6,3}
model:
  init:
    code: random_code
    lr: 3.0e-3
    draws: 8
    search: 3000    # flips at most; each search stops after 50 without a better code
    restarts: ${small_mdp:${env},2,8}  # searches; their local optima differ widely
    by_start: ${small_mdp:${env},true,false}
    steps: ${many_actions:${env},2000,1000}  # the fit's Adam steps (docs/tradeoff.md: 300
    # were too few; above 10 actions 1000 were too few)
  net:
    start_feedback: ${small_mdp:${env},true,false}
    decoder_input: ${small_mdp:${env},start_pairs,pairs}
  loss:
    encoder: search
  search:
    messages: 4
    anchor: 1.0
  optim:
    decoder_steps: 4
    lr_encoder: 3.0e-5
    lr_decoder: 3.0e-3
  control:
    of: played
    lam: 0.1
    update: dual
    dual_lr: 0.5
  tail:
    encoder_iterations: 400
    optimizer: fresh
    start: best_met   # a code whose flips spent the reward goes back to the best that met it
data:
  batch_size: 256
callbacks:
  stop_below: 1.0e-9   # stop at the first validation without a bit error (reward met)
iterations: 600      # 400 with the encoder, then 200 of the decoder alone
val_every: 50
