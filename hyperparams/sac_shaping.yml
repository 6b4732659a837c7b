# Baseline: SAC on the summed shaping, r = r_o + sum_i f_i ("traditional" reward shaping, unit weights).
# rl_zoo3 train --algo sac --env <id> -conf hyperparams/sac_shaping.yml
# Same SAC settings per env as hyperparams/mrf.yml (less MRF's own knobs) and as the other sac_*.yml,
# so that every method differs only in what it learns from. The discrete shipped envs (RandomWalk-v0,
# HungryThirsty-v0) have no entry: SB3's SAC has no discrete-action version.

# ---------------------------------------------------------------- envs shipped with sb3-mrf

# The env's own shaping rewards, summed into the reward
MountainCarContinuousShaped-v1:
  env_wrapper: sb3_mrf.wrappers.SummedShapingWrapper
  n_timesteps: !!float 5e4
  policy: 'MlpPolicy'
  learning_rate: !!float 3e-4
  buffer_size: 50000
  batch_size: 512
  ent_coef: 0.1
  train_freq: 32
  gradient_steps: 32
  gamma: 0.9999
  tau: 0.01
  learning_starts: 0
  # the exploration noise of mrf.yml's entry, so that the methods differ only in what they learn from
  noise_type: 'ornstein-uhlenbeck'
  noise_std: 0.5
  policy_kwargs: "dict(net_arch=[64, 64])"

# The env's own shaping rewards, summed into the reward
LunarLanderContinuousSparse-v3:
  env_wrapper: sb3_mrf.wrappers.SummedShapingWrapper
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  batch_size: 256
  learning_rate: lin_7.3e-4
  buffer_size: 1000000
  ent_coef: 'auto'
  gamma: 0.99
  tau: 0.01
  learning_starts: 10000
  policy_kwargs: "dict(net_arch=[256, 256])"

# The env's own shaping rewards, summed into the reward
HopperShaped-v5:
  env_wrapper: sb3_mrf.wrappers.SummedShapingWrapper
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  learning_starts: 10000
  policy_kwargs: "dict(net_arch=[256, 256])"

# ---------------------------------------------------------------- the zoo's standard continuous tasks

# The same shaping set as mrf.yml (PendulumShaping), summed into the reward
Pendulum-v1:
  env_wrapper:
    - sb3_mrf.shaping_sets.PendulumShaping
    - sb3_mrf.wrappers.SummedShapingWrapper
  n_timesteps: 20000
  policy: 'MlpPolicy'
  learning_rate: !!float 1e-3
  policy_kwargs: "dict(net_arch=[64, 64])"

# The same shaping set as mrf.yml (MountainCarContinuousShaping), summed into the reward
MountainCarContinuous-v0:
  env_wrapper:
    - sb3_mrf.shaping_sets.MountainCarContinuousShaping
    - sb3_mrf.wrappers.SummedShapingWrapper
  n_timesteps: !!float 5e4
  policy: 'MlpPolicy'
  learning_rate: !!float 3e-4
  buffer_size: 50000
  batch_size: 512
  ent_coef: 0.1
  train_freq: 32
  gradient_steps: 32
  gamma: 0.9999
  tau: 0.01
  learning_starts: 0
  policy_kwargs: "dict(net_arch=[64, 64])"

# The same shaping set as mrf.yml (LunarLanderContinuousShaping), summed into the reward
LunarLanderContinuous-v3:
  env_wrapper:
    - sb3_mrf.shaping_sets.LunarLanderContinuousShaping
    - sb3_mrf.wrappers.SummedShapingWrapper
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  batch_size: 256
  learning_rate: lin_7.3e-4
  buffer_size: 1000000
  ent_coef: 'auto'
  gamma: 0.99
  tau: 0.01
  learning_starts: 10000
  policy_kwargs: "dict(net_arch=[256, 256])"

# The same shaping set as mrf.yml (HopperShaping), summed into the reward
Hopper-v5:
  env_wrapper:
    - sb3_mrf.shaping_sets.HopperShaping
    - sb3_mrf.wrappers.SummedShapingWrapper
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  learning_starts: 10000
  policy_kwargs: "dict(net_arch=[256, 256])"
