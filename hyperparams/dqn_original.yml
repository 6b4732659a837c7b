# Baseline: SB3's DQN on the original reward r_o, the standard discrete reference.
# rl_zoo3 train --algo dqn --env <id> -conf hyperparams/dqn_original.yml
# The zoo has DQN configs for CartPole-v1 but not for the shipped discrete envs. These start from the zoo's
# CartPole-v1 DQN entry (rl_zoo3 2.9 hyperparams/dqn.yml) with the same learning rate, buffer, batch size,
# learning_starts, gamma and nets as hyperparams/mrf.yml's entry, so that DQN differs from MRF in the
# algorithm only. Exploration decays over the first 10% (Random Walk: 20%) of the budget.

# Sec. 4.1 chain, 10-step episodes
RandomWalk-v0:
  n_timesteps: !!float 1e4
  policy: 'MlpPolicy'
  learning_rate: !!float 1e-3
  buffer_size: 10000
  batch_size: 64
  learning_starts: 200
  gamma: 0.99
  target_update_interval: 100
  train_freq: 1
  gradient_steps: 1
  exploration_fraction: 0.2
  exploration_final_eps: 0.05
  policy_kwargs: "dict(net_arch=[64, 64])"

# Sec. 4.2 gridworld, 200-step episodes
HungryThirsty-v0:
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  learning_rate: !!float 3e-4
  buffer_size: 200000
  batch_size: 128
  learning_starts: 1000
  gamma: 0.99
  target_update_interval: 1000
  train_freq: 4
  gradient_steps: 1
  exploration_fraction: 0.1
  exploration_final_eps: 0.05
  policy_kwargs: "dict(net_arch=[64, 64])"
