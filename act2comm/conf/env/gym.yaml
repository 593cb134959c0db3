# Any gymnasium environment with a tabular model: env=gym env.id=FrozenLake-v1, its
# gymnasium.make options added with + (+env.kwargs.map_name=8x8 +env.kwargs.is_slippery=false);
# terminal states restart (see act2comm.envs.gym_env).
name: gym
id: FrozenLake-v1
kwargs: {}
