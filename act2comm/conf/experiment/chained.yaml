# @package _global_
# The trade-off recipe (experiment/tradeoff.yaml) with a tail-biting chained code: round tau's
# rules keyed by block tau - 1 too, the first round's by the last block (coder/chained.py),
# decoded by exact inference on the cycle of blocks from round scores that start at the code's
# log-likelihoods and then train (model.net.decoder_input=chain_pairs, model.init.decoder).
# The encoder sees the block before in each message row (model.net.previous_block, a deviation
# from the paper's encoder), is fitted to the searched code and then kept (a fixed_code row);
# 128 wide, so that its head can hold the 2^(2 mu) rows (a, v) (32 wide it played 99.92% of
# the entries at Catch the Ball and missed the reward). docs/tradeoff.md, "Rounds keyed by
# the block before".
#   python train.py +experiment=chained env=NAME [env.p=P] code.rate=R code.min_reward=V
# model.net.chain_memory=2 keys each round by the two blocks before (V^3 rows a round);
# model.init.aim=0 aims the search at V itself, where the quarter of the way to V* costs much
# of C(V) (FrozenLake 8x8; docs/large_mdps.md).
defaults:
  - tradeoff
code:
  mu: ${many_states:${env},2,3}  # 2 bits a block above 128 states (the chained search's cost)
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
  tail:
    encoder_iterations: 0
