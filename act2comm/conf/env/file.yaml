# A user's MDP: env=file env.path=my_mdp.npz (.npz, .json or .yaml with T, r, initial_state).
name: file
path: ???
