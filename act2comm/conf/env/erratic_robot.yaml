# Erratic Robot (App. E): 4x4 grid with bombs and goods; a move overshoots with probability p.
name: erratic_robot
p: 0.2
