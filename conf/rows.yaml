# The rows of results/README.md: how each is trained and evaluated, and the paper's number
# (SPEC 3). `make reproduce ROW=name` (python -m act2comm.reproduce name) re-runs one:
#   train:   overrides of `python train.py` (the budget is sized for 2 CPU cores)
#   map:     also evaluate with decoder=ml (exact MAP) on map_messages messages
#   paper:   the paper's BER at this point (null: not in the paper)
# Every row is also evaluated against the random-coding baseline at the same env, k, R and
# reward level (scheme=random_code, code.target=capacity at the row's min_reward, or the
# unconstrained capacity-achieving policy for lambda = 0 rows).
defaults:             # every row's unless it says otherwise
  messages: 100000    # neural decoder
  map: true
  map_messages: 10000  # exact MAP (the prefix tree for a feedback code is slow)
  random_code_messages: 20000

rows:
  wheel_r13:
    what: Lucky Wheel, lambda = 0, k = 12, R = 1/3
    train: [+experiment=wheel, iterations=1500, data.batch_size=512, model.lr_schedule=cosine]
    paper: 1.06e-3
  wheel_r12:
    what: Lucky Wheel, lambda = 0, k = 12, R = 1/2
    train: [+experiment=wheel, code.rate=1/2, iterations=1500, data.batch_size=512,
            model.lr_schedule=cosine]
    paper: 1.16e-2
  wheel_r15:
    what: Lucky Wheel, lambda = 0, k = 12, R = 1/5
    train: [+experiment=wheel, code.rate=1/5, iterations=1500, data.batch_size=512,
            model.lr_schedule=cosine]
    paper: 2.84e-5
  ball_p0_v15_r15:
    what: Catch the Ball p = 0, V = 1.5, R = 1/5
    train: [+experiment=ball_p0, iterations=600, data.batch_size=512, model.lr_encoder=3e-3,
            model.lr_decoder=3e-3, model.lr_critic=3e-3, model.lr_schedule=cosine]
    paper: 0.0
  robot_v045_r15:
    what: Erratic Robot p = 0.2, V = 0.45, R = 1/5
    train: [+experiment=robot_p02, iterations=600, data.batch_size=512, model.lr_encoder=3e-3,
            model.lr_decoder=3e-3, model.lr_critic=3e-3, model.lr_schedule=cosine]
    paper: 0.0
