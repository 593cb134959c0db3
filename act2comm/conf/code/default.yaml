# The communication problem: k bits in n = k / R steps, blocks of mu bits.
k: 12
mu: 3
rate: 1/3          # a fraction or a decimal; n = k / R must be an integer
target: optimal    # optimal | capacity | a policy file (.npy/.json/.yaml) or an inline matrix
min_reward: null   # V for target=capacity (pi*_V of Theorem 2)
