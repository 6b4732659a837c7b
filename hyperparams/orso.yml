# Baseline: online reward selection in the spirit of ORSO (Zhang et al. 2024), sb3_mrf.benchmark.orso.ORSO.
# rl_zoo3 train --algo orso --env <id>   (this file is --algo orso's default config)
# One SAC learner per shaping term i of mrf.yml's entry, each on r_o + f_i with its own replay buffer, sharing the step
# budget: UCB1 on the r_o returns of the learners' training episodes picks the learner of each round, and evaluation
# acts with the learner it rates best. Each entry is sac_original.yml's entry of the env (every learner's SAC settings)
# with the env_wrapper of mrf.yml's entry (the terms MRF gets), and the round length.
# Box actions only: the learners are SB3's SAC, which has no discrete version.

# ---------------------------------------------------------------- envs shipped with sb3-mrf

# approach, away and the entry's novelty term
MountainCarContinuousShaped-v1:
  env_wrapper: [{sb3_mrf.shaping_sets.CountNoveltyShaping: {beta: 1.0, bin_size: [0.1, 0.01]}}]
  # a round is at least this many steps and ends with an episode
  round_steps: 1000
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
  noise_type: 'ornstein-uhlenbeck'
  noise_std: 0.5
  policy_kwargs: "dict(net_arch=[64, 64])"

# The entry's only term, the sum of gymnasium's four: one learner, SAC on the summed shaping (sac_rs)
LunarLanderContinuousSparse-v3:
  env_wrapper: [{sb3_mrf.wrappers.SummedShapingTerm: {keep_terms: False}}]
  round_steps: 1000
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

# forward, healthy, ctrl: the env's own terms (the entry has no env_wrapper)
HopperShaped-v5:
  round_steps: 1000
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  learning_starts: 10000
  policy_kwargs: "dict(net_arch=[256, 256])"

# ---------------------------------------------------------------- the zoo's standard continuous tasks

# speed, approach
MountainCarContinuous-v0:
  env_wrapper: sb3_mrf.shaping_sets.MountainCarContinuousShaping
  round_steps: 1000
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
