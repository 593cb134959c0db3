# A random MDP (act2comm.envs.random_mdp): every (s, x) row spreads Dirichlet(1) mass over
# n_next random successors (all states when null); action 0 also reaches s + 1. Rewards are
# standard normal. env=random env.n_states=64 env.n_actions=5 env.seed=0
name: random
n_states: 10
n_actions: 3
n_next: null
seed: 0
