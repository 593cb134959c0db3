# The rows of results/README.md: how each is trained and evaluated, and the paper's number
# (the paper's reported BERs). `make reproduce ROW=name [SEED=n]` (act2comm reproduce) re-runs one:
#   train:   overrides of `python train.py` that define the point
#   budget:  overrides that size the training for 2 CPU cores (appended to train)
#   map:     also evaluate with decoder=ml (exact MAP) on map_messages messages
#   paper:   the paper's BER at this point (null: not in the paper)
#   superseded_by: a row at the same point and of the same kind with a lower BER; the zoo
#            keeps this row's JSONs, not its checkpoint (as for every seed but 0)
# Every row is also evaluated against the random-coding baseline at the same env, k, R and
# reward level (scheme=random_code, code.target=capacity at the row's min_reward, or the
# unconstrained capacity-achieving policy for lambda = 0 rows).
defaults:               # every row's unless it says otherwise
  budget: [iterations=600, data.batch_size=256,
           model.optim.lr_encoder=3e-3, model.optim.lr_decoder=3e-3, model.optim.lr_critic=3e-3]
  messages: 100000      # neural decoder
  map: true
  map_messages: 10000   # exact MAP (the prefix tree of a feedback code is the slow one)
  random_code_messages: 20000

# the trade-off rows: the control loss on the actions actually played (model.control.of=
# played: with the paper's codeword frequencies the zoo's codes matched f_U to pi and still
# missed the reward by 0.2-0.5), lambda by dual ascent on the reward (model.control.update=dual,
# from 20, after a 100-iteration warm-up; lambda = 20 from the start collapsed the code on
# Catch the Ball, a fixed lambda = 200 met the reward but left BER 0.15-0.30: README,
# "Reproducing the paper"). The robot rows take gamma = 10: at gamma = 50 and a fixed
# lambda = 200 its 5-action f_hat moved too little (reward 0.37 of 0.45 after 600 iterations)
tradeoff_budget: &tradeoff [iterations=600, data.batch_size=256, model.control.lam=20,
                            model.control.update=dual, model.control.warmup=100,
                            model.control.of=played, model.optim.lr_encoder=3e-3,
                            model.optim.lr_decoder=3e-3, model.optim.lr_critic=3e-3]

rows:
  # --- pure communication, Lucky Wheel, k = 12, mu = 3 (the paper's message-length table)
  wheel_r12:
    what: Lucky Wheel, lambda = 0, R = 1/2
    train: [+experiment=wheel, code.rate=1/2]
    paper: 1.16e-2
  wheel_r13:
    what: Lucky Wheel, lambda = 0, R = 1/3
    train: [+experiment=wheel]
    paper: 1.06e-3
  wheel_r15:
    what: Lucky Wheel, lambda = 0, R = 1/5
    train: [+experiment=wheel, code.rate=1/5]
    paper: 2.84e-5
  # --- the same three points with our model-based encoder objective (no critic): greedy
  # flips on the rounds' union-Bhattacharyya bound (model.loss.encoder=search,
  # act2comm/coder/bound.py), four decoder steps per iteration; README, "Training"
  wheel_r12_search:
    what: Lucky Wheel, lambda = 0, R = 1/2, union-bound search encoder
    train: [+experiment=wheel, code.rate=1/2, model.loss.encoder=search, model.loss.bound_gamma=20,
            model.optim.decoder_steps=4]
    paper: 1.16e-2
    budget: &search [iterations=600, data.batch_size=256, model.optim.lr_encoder=3e-3,
                     model.optim.lr_decoder=3e-3]
    messages: 200000
  wheel_r13_search:
    what: Lucky Wheel, lambda = 0, R = 1/3, union-bound search encoder
    superseded_by: wheel_r13_search_xl  # the same point and kind, a lower BER: JSONs only
    train: [+experiment=wheel, model.loss.encoder=search, model.loss.bound_gamma=20,
            model.optim.decoder_steps=4]
    paper: 1.06e-3
    budget: [iterations=1000, data.batch_size=256, model.optim.lr_encoder=3e-3, model.optim.lr_decoder=3e-3]
    messages: 200000
  wheel_r13_search_long:
    what: Lucky Wheel, lambda = 0, R = 1/3, union-bound search encoder, 2000 iterations
    superseded_by: wheel_r13_search_xl  # the same point and kind, a lower BER: JSONs only
    train: [+experiment=wheel, model.loss.encoder=search, model.loss.bound_gamma=20,
            model.optim.decoder_steps=4]
    paper: 1.06e-3
    budget: [iterations=2000, data.batch_size=256, model.optim.lr_encoder=3e-3, model.optim.lr_decoder=3e-3]
    messages: 200000
  wheel_r15_search:
    what: Lucky Wheel, lambda = 0, R = 1/5, union-bound search encoder
    superseded_by: wheel_r15_search_xl  # the same point and kind, a lower BER: JSONs only
    train: [+experiment=wheel, code.rate=1/5, model.loss.encoder=search, model.loss.bound_gamma=20,
            model.optim.decoder_steps=4]
    paper: 2.84e-5
    budget: *search
    messages: 200000
  wheel_r15_search_ft:
    what: wheel_r15_search, then 1000 iterations of its decoder alone (rate decayed by cosine)
    superseded_by: wheel_r15_search_xl  # the same point and kind, a lower BER: JSONs only
    train: [+experiment=wheel, code.rate=1/5, model.loss.encoder=search, model.loss.bound_gamma=20,
            model.optim.decoder_steps=4, model.tail.encoder_iterations=600]
    paper: 2.84e-5
    budget: [iterations=1600, data.batch_size=256, model.optim.lr_encoder=3e-3, model.optim.lr_decoder=3e-3]
    messages: 200000
  wheel_r13_search_xl:
    what: wheel_r13_search_long resumed to 3500 encoder iterations, then 1500 of its decoder alone
    train: [+experiment=wheel, model.loss.encoder=search, model.loss.bound_gamma=20,
            model.optim.decoder_steps=4, model.tail.encoder_iterations=3500]
    paper: 1.06e-3
    budget: [iterations=5000, data.batch_size=256, model.optim.lr_encoder=3e-3, model.optim.lr_decoder=3e-3]
    messages: 500000
  wheel_r15_search_xl:
    what: wheel_r15_search resumed to 1600 encoder iterations, then 2400 of its decoder alone
    train: [+experiment=wheel, code.rate=1/5, model.loss.encoder=search, model.loss.bound_gamma=20,
            model.optim.decoder_steps=4, model.tail.encoder_iterations=1600]
    paper: 2.84e-5
    budget: [iterations=4000, data.batch_size=256, model.optim.lr_encoder=3e-3, model.optim.lr_decoder=3e-3]
    messages: 500000
  # --- the encoder started at the simplex code (model.init.code=simplex, ours; README,
  # "Training"), kept fixed (encoder_iterations=0): only the decoder trains
  wheel_r12_simplex:
    what: Lucky Wheel, lambda = 0, R = 1/2, encoder fitted to the simplex (6, 3) code, decoder trained
    train: [+experiment=wheel, code.rate=1/2, model.init.code=simplex,
            model.tail.encoder_iterations=0, model.optim.decoder_steps=4]
    paper: 1.16e-2
    budget: &simplex [iterations=1000, data.batch_size=256, model.optim.lr_encoder=3e-3,
                      model.optim.lr_decoder=3e-3]
    messages: 200000
  wheel_r13_simplex:
    what: Lucky Wheel, lambda = 0, R = 1/3, encoder fitted to the simplex (9, 3) code, decoder trained
    train: [+experiment=wheel, model.init.code=simplex, model.tail.encoder_iterations=0,
            model.optim.decoder_steps=4]
    paper: 1.06e-3
    budget: *simplex
    messages: 200000
  wheel_r15_simplex:
    what: Lucky Wheel, lambda = 0, R = 1/5, encoder fitted to the simplex (15, 3) code, decoder trained
    superseded_by: wheel_r15_simplex_12000  # the same point and kind, a lower BER: JSONs only
    train: [+experiment=wheel, code.rate=1/5, model.init.code=simplex,
            model.tail.encoder_iterations=0, model.optim.decoder_steps=4]
    paper: 2.84e-5
    budget: [iterations=2000, data.batch_size=256, model.optim.lr_encoder=3e-3, model.optim.lr_decoder=3e-3]
    messages: 400000
  wheel_r15_simplex_long:
    what: wheel_r15_simplex with a 5000-iteration budget (the decoder's curve was still falling)
    superseded_by: wheel_r15_simplex_12000  # the same point and kind, a lower BER: JSONs only
    train: [+experiment=wheel, code.rate=1/5, model.init.code=simplex,
            model.tail.encoder_iterations=0, model.optim.decoder_steps=4]
    paper: 2.84e-5
    budget: [iterations=5000, data.batch_size=256, model.optim.lr_encoder=3e-3, model.optim.lr_decoder=3e-3]
    messages: 400000
  wheel_r15_simplex_8000:
    what: wheel_r15_simplex_long seed 0 resumed to 8000 iterations (its cosine goes on from 5000 of 8000)
    superseded_by: wheel_r15_simplex_12000  # the same point and kind, a lower BER: JSONs only
    train: [+experiment=wheel, code.rate=1/5, model.init.code=simplex,
            model.tail.encoder_iterations=0, model.optim.decoder_steps=4]
    paper: 2.84e-5
    budget: [iterations=8000, data.batch_size=256, model.optim.lr_encoder=3e-3, model.optim.lr_decoder=3e-3]
    messages: 400000
  wheel_r15_simplex_12000:
    what: wheel_r15_simplex_8000 resumed to 12000 iterations (its cosine goes on from 8000 of 12000)
    train: [+experiment=wheel, code.rate=1/5, model.init.code=simplex,
            model.tail.encoder_iterations=0, model.optim.decoder_steps=4]
    paper: 2.84e-5
    budget: [iterations=12000, data.batch_size=256, model.optim.lr_encoder=3e-3, model.optim.lr_decoder=3e-3]
    messages: 1600000
  # --- stretch: Markov (model.net.feedback=false) against feedback codes, the search encoder at
  # the budgets of wheel_r13_search and wheel_r15_search
  wheel_r13_search_markov:
    what: wheel_r13_search with a Markov encoder (no feedback)
    train: [+experiment=wheel, model.loss.encoder=search, model.loss.bound_gamma=20,
            model.optim.decoder_steps=4, model.net.feedback=false]
    paper: 1.06e-3
    budget: [iterations=1000, data.batch_size=256, model.optim.lr_encoder=3e-3, model.optim.lr_decoder=3e-3]
    messages: 200000
  wheel_r15_search_markov:
    what: wheel_r15_search with a Markov encoder (no feedback)
    train: [+experiment=wheel, code.rate=1/5, model.loss.encoder=search, model.loss.bound_gamma=20,
            model.optim.decoder_steps=4, model.net.feedback=false]
    paper: 2.84e-5
    budget: *search
    messages: 200000
  # --- trade-off points (the paper's trade-off figures): target pi*_V, lambda = 20
  wheel_v15_r13:
    what: Lucky Wheel, V = 1.5, R = 1/3
    superseded_by: recipe_wheel_v15_r13  # the same point and kind, a lower BER: JSONs only
    train: [+experiment=wheel, code.target=capacity, code.min_reward=1.5, model.control.lam=20]
    paper: 4.5e-2
    budget: *tradeoff
  wheel_v15_r15:
    what: Lucky Wheel, V = 1.5, R = 1/5
    superseded_by: recipe_wheel_v15_r15  # the same point and kind, a lower BER: JSONs only
    train: [+experiment=wheel, code.rate=1/5, code.target=capacity, code.min_reward=1.5,
            model.control.lam=20]
    paper: 8.0e-3
    budget: *tradeoff
  ball_p0_v15_r15:
    what: Catch the Ball p = 0, V = 1.5, R = 1/5
    superseded_by: recipe_ball_p0_v15_r15  # the same point and kind, a lower BER: JSONs only
    train: [+experiment=paper/ball_p0]
    paper: 0.0
    budget: *tradeoff
  ball_p0_v128_r13:
    what: Catch the Ball p = 0, V = 1.28, R = 1/3
    superseded_by: recipe_ball_p0_v128_r13  # the same point and kind, a lower BER: JSONs only
    train: [+experiment=paper/ball_p0, code.rate=1/3, code.min_reward=1.28]
    paper: 0.0
    budget: *tradeoff
  ball_p02_v08_r14:
    what: Catch the Ball p = 0.2, V = 0.8, R = 1/4
    superseded_by: recipe_ball_p02_v08_r14  # the same point and kind, a lower BER: JSONs only
    train: [+experiment=paper/ball_p02]
    paper: 1.5e-2
    budget: *tradeoff
  ball_p02_v08_r15:
    what: Catch the Ball p = 0.2, V = 0.8, R = 1/5
    superseded_by: recipe_ball_p02_v08_r15  # the same point and kind, a lower BER: JSONs only
    train: [+experiment=paper/ball_p02, code.rate=1/5]
    paper: null
    budget: *tradeoff
  robot_v045_r15:
    what: Erratic Robot p = 0.2, V = 0.45, R = 1/5
    superseded_by: recipe_robot_v045_r15  # the same point and kind, a lower BER: JSONs only
    train: [+experiment=paper/robot_p02, model.loss.gamma=10]
    paper: 0.0
    budget: *tradeoff
  robot_v023_r13:
    what: Erratic Robot p = 0.2, V = 0.23, R = 1/3
    superseded_by: recipe_robot_v023_r13  # the same point and kind, a lower BER: JSONs only
    train: [+experiment=paper/robot_p02, code.rate=1/3, code.min_reward=0.23, model.loss.gamma=10]
    paper: 0.0
    budget: *tradeoff
  # --- the trade-off recipe (conf/experiment/tradeoff.yaml) at every trade-off point of the
  # paper's figures: only env, rate and level set; the recipe sizes its own training
  recipe_wheel_v15_r13:
    what: Lucky Wheel, V = 1.5, R = 1/3, the trade-off recipe
    train: [+experiment=tradeoff, env=lucky_wheel, code.rate=1/3, code.min_reward=1.5]
    paper: 4.5e-2
    budget: []
    map: false
    random_code_messages: 5000
  recipe_wheel_v15_r15:
    what: Lucky Wheel, V = 1.5, R = 1/5, the trade-off recipe
    train: [+experiment=tradeoff, env=lucky_wheel, code.rate=1/5, code.min_reward=1.5]
    paper: 8.0e-3
    budget: []
    map: false
    random_code_messages: 5000
  recipe_wheel_v20_r15:
    what: Lucky Wheel, V = 2.0, R = 1/5, the trade-off recipe
    train: [+experiment=tradeoff, env=lucky_wheel, code.rate=1/5, code.min_reward=2.0]
    paper: 3.5e-2
    budget: []
    map: false
    random_code_messages: 5000
  recipe_ball_p0_v15_r15:
    what: Catch the Ball p = 0, V = 1.5, R = 1/5, the trade-off recipe
    train: [+experiment=tradeoff, env=catch_ball, env.p=0, code.rate=1/5, code.min_reward=1.5]
    paper: 0.0
    budget: []
    map: false
    random_code_messages: 5000
  recipe_ball_p0_v16_r15:
    what: Catch the Ball p = 0, V = 1.6, R = 1/5, the trade-off recipe
    train: [+experiment=tradeoff, env=catch_ball, env.p=0, code.rate=1/5, code.min_reward=1.6]
    paper: 1.0e-4
    budget: []
    map: false
    random_code_messages: 5000
  recipe_ball_p0_v128_r13:
    what: Catch the Ball p = 0, V = 1.28, R = 1/3, the trade-off recipe
    train: [+experiment=tradeoff, env=catch_ball, env.p=0, code.rate=1/3, code.min_reward=1.28]
    paper: 0.0
    budget: []
    map: false
    random_code_messages: 5000
  recipe_ball_p0_v139_r14:
    what: Catch the Ball p = 0, V = 1.39, R = 1/4, the trade-off recipe
    train: [+experiment=tradeoff, env=catch_ball, env.p=0, code.rate=1/4, code.min_reward=1.39]
    paper: 0.0
    budget: []
    map: false
    random_code_messages: 5000
  recipe_ball_p02_v08_r14:
    what: Catch the Ball p = 0.2, V = 0.8, R = 1/4, the trade-off recipe
    train: [+experiment=tradeoff, env=catch_ball, env.p=0.2, code.rate=1/4, code.min_reward=0.8]
    paper: 1.5e-2
    budget: []
    map: false
    random_code_messages: 5000
  chained_ball_p02_v08_r14:
    what: Catch the Ball p = 0.2, V = 0.8, R = 1/4, the recipe with a tail-biting chained code
    train: [+experiment=chained, env=catch_ball, env.p=0.2, code.rate=1/4, code.min_reward=0.8]
    paper: 1.5e-2
    budget: []
    random_code_messages: 5000
  chained_ball_p02_v08_r15:
    what: Catch the Ball p = 0.2, V = 0.8, R = 1/5, the recipe with a tail-biting chained code
    train: [+experiment=chained, env=catch_ball, env.p=0.2, code.rate=1/5, code.min_reward=0.8]
    paper: null
    budget: []
    random_code_messages: 5000
  recipe_robot_v045_r15:
    what: Erratic Robot p = 0.2, V = 0.45, R = 1/5, the trade-off recipe
    train: [+experiment=tradeoff, env=erratic_robot, code.rate=1/5, code.min_reward=0.45]
    paper: 0.0
    budget: []
    map: false
    random_code_messages: 5000
  recipe_robot_v057_r15:
    what: Erratic Robot p = 0.2, V = 0.57, R = 1/5, the trade-off recipe
    train: [+experiment=tradeoff, env=erratic_robot, code.rate=1/5, code.min_reward=0.57]
    paper: 2.0e-3
    budget: []
    map: false
    random_code_messages: 5000
  recipe_robot_v023_r13:
    what: Erratic Robot p = 0.2, V = 0.23, R = 1/3, the trade-off recipe
    train: [+experiment=tradeoff, env=erratic_robot, code.rate=1/3, code.min_reward=0.23]
    paper: 0.0
    budget: []
    map: false
    random_code_messages: 5000
  recipe_robot_v012_r12:
    what: Erratic Robot p = 0.2, V = 0.12, R = 1/2, the trade-off recipe
    train: [+experiment=tradeoff, env=erratic_robot, code.rate=1/2, code.min_reward=0.12]
    paper: 0.0
    budget: []
    map: false
    random_code_messages: 5000
  # --- the recipe at points outside the paper's figures, run untuned (only env, rate, level)
  recipe_ball_p02_v08_r15:
    what: Catch the Ball p = 0.2, V = 0.8, R = 1/5, the trade-off recipe (untuned point)
    train: [+experiment=tradeoff, env=catch_ball, env.p=0.2, code.rate=1/5, code.min_reward=0.8]
    paper: null
    budget: []
    map: false
    random_code_messages: 5000
  recipe_ball_p02_v12_r15:
    what: Catch the Ball p = 0.2, V = 1.2, R = 1/5, the trade-off recipe (untuned point)
    train: [+experiment=tradeoff, env=catch_ball, env.p=0.2, code.rate=1/5, code.min_reward=1.2]
    paper: null
    budget: []
    map: false
    random_code_messages: 5000
  recipe_wheel_v18_r14:
    what: Lucky Wheel, V = 1.8, R = 1/4, the trade-off recipe (untuned point)
    train: [+experiment=tradeoff, env=lucky_wheel, code.rate=1/4, code.min_reward=1.8]
    paper: null
    budget: []
    map: false
    random_code_messages: 5000
  recipe_robot_v035_r13:
    what: Erratic Robot p = 0.2, V = 0.35, R = 1/3, the trade-off recipe (untuned point)
    train: [+experiment=tradeoff, env=erratic_robot, code.rate=1/3, code.min_reward=0.35]
    paper: null
    budget: []
    map: false
    random_code_messages: 5000
  # --- long messages: the recipe at the paper's message-length table (k = 24 and 36, lambda
  # = 0: no reward term, code.min_reward=null aims at the unconstrained capacity policy) and
  # at two trade-off points at k = 24; beyond k = 16 MAP is the beam search (decoder=beam)
  recipe_wheel_k24_r12:
    what: Lucky Wheel, lambda = 0, k = 24, R = 1/2, the trade-off recipe
    train: [+experiment=tradeoff, env=lucky_wheel, code.k=24, code.rate=1/2,
            code.min_reward=null, model.control.lam=0, model.control.update=none]
    paper: 1.06e-2
    budget: []
    map_messages: 2000
  recipe_wheel_k24_r13:
    what: Lucky Wheel, lambda = 0, k = 24, R = 1/3, the trade-off recipe
    train: [+experiment=tradeoff, env=lucky_wheel, code.k=24, code.rate=1/3,
            code.min_reward=null, model.control.lam=0, model.control.update=none]
    paper: 1.02e-3
    budget: []
    map_messages: 2000
  recipe_wheel_k24_r15:
    what: Lucky Wheel, lambda = 0, k = 24, R = 1/5, the trade-off recipe
    train: [+experiment=tradeoff, env=lucky_wheel, code.k=24, code.rate=1/5,
            code.min_reward=null, model.control.lam=0, model.control.update=none]
    paper: 1.62e-5
    budget: []  # 400 more iterations of the decoder alone did not pay (8.78e-5 -> 8.33e-5
    # on 1.6M messages at k = 24, docs/tradeoff.md) and took the row past 30 minutes
    messages: 1600000
    map_messages: 2000
  recipe_wheel_k36_r12:
    what: Lucky Wheel, lambda = 0, k = 36, R = 1/2, the trade-off recipe
    train: [+experiment=tradeoff, env=lucky_wheel, code.k=36, code.rate=1/2,
            code.min_reward=null, model.control.lam=0, model.control.update=none]
    paper: 9.15e-3
    budget: []
    map_messages: 2000
  recipe_wheel_k36_r13:
    what: Lucky Wheel, lambda = 0, k = 36, R = 1/3, the trade-off recipe
    train: [+experiment=tradeoff, env=lucky_wheel, code.k=36, code.rate=1/3,
            code.min_reward=null, model.control.lam=0, model.control.update=none]
    paper: 1.14e-3
    budget: []
    map_messages: 2000
  recipe_wheel_k36_r15:
    what: Lucky Wheel, lambda = 0, k = 36, R = 1/5, the trade-off recipe
    train: [+experiment=tradeoff, env=lucky_wheel, code.k=36, code.rate=1/5,
            code.min_reward=null, model.control.lam=0, model.control.update=none]
    paper: 2.06e-5
    budget: []  # 1000 iterations (a run stopped at 850) gave 4.48e-5 where 600 give 8.65e-5
    # on 1.6M messages, both above the paper, and took the row past 30 minutes (32 min)
    messages: 1600000
    map_messages: 2000
  recipe_wheel_k128_r13:
    what: Lucky Wheel, lambda = 0, k = 128, R = 1/3, the trade-off recipe, causal encoder
    train: [+experiment=tradeoff, env=lucky_wheel, code.k=128, code.mu=4, code.rate=1/3,
            code.min_reward=null, model.control.lam=0, model.control.update=none,
            model.net.encoder_attention=causal]
    paper: null
    budget: []
    map: false  # the beam at 32 rounds of 16 values is a decoder for thousands of messages
  recipe_ball_p02_v08_r14_k128:
    what: Catch the Ball p = 0.2, V = 0.8, R = 1/4, k = 128, the trade-off recipe, causal encoder
    train: [+experiment=tradeoff, env=catch_ball, env.p=0.2, code.k=128, code.mu=4,
            code.rate=1/4, code.min_reward=0.8, model.net.encoder_attention=causal,
            model.search.rounds=4]  # 4 of the 32 rounds scored an iteration: 30 minutes
    paper: null
    budget: []
    map: false
  recipe_ball_p02_v08_r14_k24:
    what: Catch the Ball p = 0.2, V = 0.8, R = 1/4, k = 24, the trade-off recipe
    train: [+experiment=tradeoff, env=catch_ball, env.p=0.2, code.k=24, code.rate=1/4,
            code.min_reward=0.8]
    paper: null
    budget: []
    map: false
  recipe_robot_v045_r15_k24:
    what: Erratic Robot p = 0.2, V = 0.45, R = 1/5, k = 24, the trade-off recipe
    train: [+experiment=tradeoff, env=erratic_robot, code.k=24, code.rate=1/5,
            code.min_reward=0.45]
    paper: null
    budget: []
    map: false
