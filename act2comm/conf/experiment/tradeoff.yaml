# @package _global_
# The rate-reward trade-off recipe: python train.py +experiment=tradeoff env=NAME [env.p=P]
#   code.rate=R code.min_reward=V
# 1. The encoder is fitted to one round code for every round (model.encoder_init=random_code,
#    init_search): of init_draws codes drawn from pi*_V of Theorem 2 (the target at the
#    level V) the best by the union-Bhattacharyya bound, then improved by greedy entry flips
#    of that bound that keep the code's exact long-run reward at V + 0.01 or above.
# 2. Training goes on from there: the decoder learns the code (model.decoder_input=pairs: a
#    learned vector per (step, s_t, s_{t+1}), summed over the round, the form of a round's
#    log-likelihood; at Catch the Ball p = 0.2, V = 1.2, R = 1/5 it took the validation BER to
#    1.3e-2 at iteration 50 where the concatenated one-hots gave 5.3e-2), and the encoder moves by
#    greedy flips of the bound that also weigh the round's exact expected reward by lambda
#    (model.encoder_loss=search, coder/bound.py), held at the flipped code by an anchoring
#    cross-entropy (model.search_anchor) at a small rate (lr_encoder 3e-5: at 3e-4 and above
#    the shared network's steps drifted the fitted code by percents of its entries a step).
#    lambda follows the reward by dual ascent on the actions played.
# 3. After encoder_iterations the code is fixed and the decoder trains alone with a fresh
#    optimizer (model.tail_optimizer=fresh) at a cosine-decayed rate: on Catch the Ball p = 0,
#    V = 1.5, R = 1/5 that tail took the neural BER from 3.3e-4 to 1.3e-5 (102400 messages),
#    where 200 decoder-only iterations with the optimizer's training state left it at 2.9e-4.
#    Where the last validation before the tail missed the reward level, the tail starts from
#    the networks of the best validation that met it (model.tail_from=best_met).
# 4. On an MDP of at most 4 states (the Lucky Wheel) the blocks are mu = 6 bits and the code is
#    one round code per start state s_tau (model.init_by_start), which the encoder sees in its
#    feedback (model.start_feedback) and the decoder keys its pairs by (start_pairs); 2 searches
#    instead of 8 keep the 4^6-value search to minutes. At the wheel's V = 1.8, R = 1/4 this took
#    the neural BER from 2.2e-2 (mu = 3, one round code) to 9.3e-3. Larger MDPs keep mu = 3:
#    their mu = 6 search would take hours (its cost grows as 4^mu |S|^2).
code:
  target: capacity
  mu: ${small_mdp:${env},6,3}
model:
  encoder_init: random_code
  init_lr: 3.0e-3
  init_draws: 8
  init_search: 3000    # flips at most; each search stops after 50 without a better code
  init_restarts: ${small_mdp:${env},2,8}  # searches; their local optima differ widely
  init_by_start: ${small_mdp:${env},true,false}
  start_feedback: ${small_mdp:${env},true,false}
  init_steps: 1000     # at 300 the robot's 5-action fit reached 96.7% and missed V by 0.03
  encoder_loss: search
  search_messages: 4
  search_anchor: 1.0
  decoder_steps: 4
  decoder_input: ${small_mdp:${env},start_pairs,pairs}
  control_on: played
  lam: 0.1
  lam_update: dual
  dual_lr: 0.5
  lr_encoder: 3.0e-5
  lr_decoder: 3.0e-3
  encoder_iterations: 400
  tail_optimizer: fresh
  tail_from: best_met   # a code whose flips spent the reward goes back to the best that met it
data:
  batch_size: 256
callbacks:
  stop_below: 1.0e-9   # stop at the first validation without a bit error (reward met)
iterations: 600      # 400 with the encoder, then 200 of the decoder alone
val_every: 50
