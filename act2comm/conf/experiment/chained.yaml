# @package _global_
# The trade-off recipe (experiment/tradeoff.yaml) with a chained code: round tau's rules keyed
# by block tau - 1 too (coder/chained.py), decoded by exact inference on the chain of blocks
# from learned round scores (model.net.decoder_input=chain_pairs). The encoder is fitted to the
# searched code and then kept (a fixed_code row); 128 wide, so that its head can hold the
# 2^(2 mu) rows (a, v) (32 wide it played 99.92% of the entries at Catch the Ball and missed
# the reward). docs/tradeoff.md, "Rounds keyed by the block before".
#   python train.py +experiment=chained env=NAME [env.p=P] code.rate=R code.min_reward=V
defaults:
  - tradeoff
code:
  mu: 3
model:
  init:
    chain: true
    by_start: false
    decoder: true  # the chain decoder starts as the searched code's exact MAP
  net:
    d: 128
    start_feedback: false
    feedback: false  # a chained code depends on the message alone
    previous_block: true  # round 1 sees the last block (tail-biting)
    decoder_input: chain_pairs
  optim:
    lr_decoder: 0.02  # the chain decoder's scores at 3e-3 were still far from the code's
    # log-likelihoods after 600 iterations (docs/tradeoff.md)
  tail:
    encoder_iterations: 0
