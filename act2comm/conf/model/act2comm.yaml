# Networks (the paper's App. E sizes) and training weights.
d: 32
decoder_d: null       # the decoder's width (null: d, or 2^(mu+1) where wider: a round's row
                      # carries the scores of its 2^mu values; docs/tradeoff.md)
encoder_layers: 2     # L_t
decoder_layers: 4     # L_r
heads: 4
critic_hidden: 48
fast_path: true       # the transformers written out with a compiled attention, and fused Adam
                      # (docs/benchmarks.md) | false: torch's own layers and Adam, the reference;
                      # the same function, checkpoints load either way
feedback: true        # false: the Markov variant (message blocks only)
start_feedback: false # true: the first round's feedback C^(1) holds the state the message starts
                      # in, where the paper's is 0 (ours), so every round's rules may depend on
                      # the round's start state (needs feedback: true)
decoder_input: transitions  # transitions (s_t, s_{t+1}) | states (the paper's literal input) |
                      # pairs: a learned vector per (step of the round, s_t, s_{t+1}), summed
                      # over the round (ours; the form of a round's log-likelihood) |
                      # start_pairs: keyed by the round's start state too (for init_by_start)
# how states (and actions) enter the networks: onehot (default), index (the paper's literal
# scalar indices, which learn far slower: on Catch the Ball p = 0, R = 1/5, 60 iterations
# gave validation BER 0.30 with index, 0.05 with onehot) or vector ([board, ball]).
state_repr: onehot
lam: 0.0              # lambda, weight of the control loss
control_on: codeword  # L_cont on the codeword rows f_U (the paper) | played: the actions played
lam_update: none      # none (the paper) | dual: lambda follows the reward (log-lambda += dual_lr
                      # (V(pi) - reward) per iteration, after the warm-up)
dual_lr: 0.5
lam_min: 1.0e-3       # the floor of the dual lambda
lam_warmup: 0         # iterations over which lambda ramps up from 0 (0: none, the paper)
gamma: 50.0           # temperature of f_hat
encoder_loss: critic  # critic (the paper) | bound: the gradient of the rounds' union-Bhattacharyya
                      # bound on BER from the known T | search: greedy flips on that bound, fitted
                      # by the encoder (both our additions, no critic: act2comm/coder/bound.py)
bound_gamma: 5.0      # bound: temperature of the soft actions
search_flips: 1       # search: greedy flips per codebook and iteration
search_weight: 1.0    # search: weight of the flip term (times the drop of the bound it promises)
search_messages: null # bound, search: score the code on this many of the batch's messages (null: all;
                      # the cost grows with messages x 4^mu x steps x |S|^2)
search_anchor: 0.0    # search: weight of a cross-entropy holding every entry at the flipped code
                      # (ours; keeps a warm-started code while its flipped entries move)
decoder_steps: 2      # decoder steps per iteration (the paper: 2)
encoder_iterations: null  # set: critic and encoder train only this many iterations, then the
                      # decoder alone (our addition)
tail_optimizer: resumed  # the decoder-only phase goes on with the decoder's optimizer state |
                      # fresh: Adam's moments and the Lookahead slow weights start anew there
tail_from: last       # the decoder-only phase polishes the code as it stands | best_met: where
                      # the last validation missed the reward level, the encoder and decoder
                      # of the best validation that met it (ours)
encoder_init: null    # null (the paper: random) | simplex: first fit the encoder to the linear
                      # code of the cycled nonzero mu-bit columns in every state (ours,
                      # act2comm/coder/warm_start.py; binary actions only) | random_code: to a
                      # round code drawn from the target policy (pi*_V for target=capacity)
init_steps: 300       # encoder_init: the fit's Adam steps (batch data.batch_size, rate lr_encoder)
init_draws: 16        # random_code: codes drawn; the one of lowest union bound is fitted
init_search: 0        # random_code: > 0 fits one round code for every round, improved first by
                      # up to this many greedy flips of its exact bound and long-run reward
                      # (ours, coder/warm_start.py: searched_round_code)
init_restarts: 1      # init_search: independent searches, each from its best of init_draws;
                      # the lowest bound that meets the level is fitted
init_by_start: false  # init_search: then search that code further as one round code per start
                      # state s_tau, which the encoder sees in its feedback (ours; needs
                      # start_feedback: true; coder/warm_start.py: start_state_code)
init_lr: null         # encoder_init: the fit's learning rate (null: lr_encoder)
s_in: 20              # critic inner steps per iteration
sigma_w2: 0.1         # variance of the critic's neighbour noise
lr_encoder: 1.0e-3
lr_decoder: 1.0e-3
lr_critic: 1.0e-3
lr_schedule: constant # constant (the paper) | cosine: decay over `iterations` to lr_min_ratio
lr_min_ratio: 0.05
lookahead_k: 5
lookahead_alpha: 0.5
