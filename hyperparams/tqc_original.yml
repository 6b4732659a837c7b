# Baseline: sb3-contrib's TQC on the original reward r_o alone, with the RL Zoo's tuned hyperparameters.
# rl_zoo3 train --algo tqc --env <id> -conf hyperparams/tqc_original.yml
# Each entry is the zoo's tuned TQC entry for the underlying gymnasium task (rl_zoo3 2.9 hyperparams/tqc.yml),
# copied unchanged: these envs' r_o is that task's reward or its sparse part, so the tuned settings are the
# zoo's, not this project's (the sac_*.yml share mrf.yml's settings instead). The discrete shipped envs
# (RandomWalk-v0, HungryThirsty-v0) have no entry: TQC has no discrete-action version.

# The zoo's MountainCarContinuous-v0 entry (gSDE). MountainCarContinuousShaped-v1's r_o is gymnasium's reward
# unchanged, so the entry is the same for both ids.
MountainCarContinuousShaped-v1: &mountain-car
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
  <<: *mountain-car

# The zoo's LunarLanderContinuous-v3 entry, tuned on gymnasium's dense reward; here TQC learns from the sparse
# r_o (the terminal +-100 and the fuel costs) alone.
LunarLanderContinuousSparse-v3:
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  learning_rate: lin_7.3e-4
  buffer_size: 1000000
  batch_size: 256
  ent_coef: 'auto'
  gamma: 0.99
  tau: 0.01
  train_freq: 1
  gradient_steps: 1
  learning_starts: 10000
  policy_kwargs: "dict(net_arch=[400, 300])"

# The zoo's Hopper-v4 entry (its MuJoCo defaults, and 5 of each critic's top quantiles dropped). HopperShaped-v5's
# r_o is gymnasium's Hopper-v5 reward unchanged.
HopperShaped-v5:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  learning_starts: 10000
  top_quantiles_to_drop_per_net: 5
