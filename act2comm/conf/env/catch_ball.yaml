# Catch the Ball (App. E): 3x3 grid, 27 states; the board's move fails with probability p.
# The paper's experiments use p = 0 and p = 0.2.
name: catch_ball
p: 0.2
reward: 5.0
