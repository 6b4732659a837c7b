# Reference: the RL Zoo's own tuned SAC with gSDE for MountainCarContinuous-v0 (rl_zoo3 2.9
# hyperparams/sac.yml, copied unchanged), on r_o, the strongest single-reward reference on Mountain Car.
# rl_zoo3 train --algo sac --env MountainCarContinuousShaped-v1 -conf hyperparams/sac_gsde.yml
# MountainCarContinuousShaped-v1's r_o is gymnasium's reward unchanged, so the entry is the same for both ids.

MountainCarContinuousShaped-v1:
  n_timesteps: !!float 50000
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
  use_sde: True
  policy_kwargs: "dict(log_std_init=-3.67, net_arch=[64, 64], use_expln=True)"

MountainCarContinuous-v0:
  n_timesteps: !!float 50000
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
  use_sde: True
  policy_kwargs: "dict(log_std_init=-3.67, net_arch=[64, 64], use_expln=True)"
