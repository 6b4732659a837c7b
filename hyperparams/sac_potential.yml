# Baseline: SAC with potential-based shaping (Ng et al. 1999), r = r_o + gamma Phi(s') - Phi(s).
# rl_zoo3 train --algo sac --env <id> -conf hyperparams/sac_potential.yml
# The wrapper's gamma is the agent's, so the optimal policy is unchanged.
# Same SAC settings per env as hyperparams/mrf.yml (less MRF's own knobs) and as the other sac_*.yml,
# so that every method differs only in what it learns from. The discrete shipped envs (RandomWalk-v0,
# HungryThirsty-v0) have no entry: SB3's SAC has no discrete-action version.

# ---------------------------------------------------------------- envs shipped with sb3-mrf

# Phi = -|x_goal - x|, the approach term as a potential
MountainCarContinuousShaped-v1:
  env_wrapper:
    - sb3_mrf.shaping_sets.PotentialShaping:
        potential: sb3_mrf.shaping_sets.mountain_car_potential
        gamma: 0.9999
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

# Phi = gymnasium's own lander potential, i.e. its dense shaping put back, policy-invariantly
LunarLanderContinuousSparse-v3:
  env_wrapper:
    - sb3_mrf.shaping_sets.PotentialShaping:
        potential: sb3_mrf.shaping_sets.lunar_lander_potential
        gamma: 0.99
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

# Phi = -10 |torso angle|
HopperShaped-v5:
  env_wrapper:
    - sb3_mrf.shaping_sets.PotentialShaping:
        potential: sb3_mrf.shaping_sets.hopper_potential
        gamma: 0.99
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  learning_starts: 10000
  policy_kwargs: "dict(net_arch=[256, 256])"

# ---------------------------------------------------------------- the zoo's standard continuous tasks

# Phi = cos(theta), the tip's height
Pendulum-v1:
  env_wrapper:
    - sb3_mrf.shaping_sets.PotentialShaping:
        potential: sb3_mrf.shaping_sets.pendulum_potential
        gamma: 0.99
  n_timesteps: 20000
  policy: 'MlpPolicy'
  learning_rate: !!float 1e-3
  policy_kwargs: "dict(net_arch=[64, 64])"

# Phi = -|x_goal - x|, the approach term as a potential
MountainCarContinuous-v0:
  env_wrapper:
    - sb3_mrf.shaping_sets.PotentialShaping:
        potential: sb3_mrf.shaping_sets.mountain_car_potential
        gamma: 0.9999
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

# Phi = gymnasium's lander potential once more, on top of its already shaped reward
LunarLanderContinuous-v3:
  env_wrapper:
    - sb3_mrf.shaping_sets.PotentialShaping:
        potential: sb3_mrf.shaping_sets.lunar_lander_potential
        gamma: 0.99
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

# Phi = -10 |torso angle|
Hopper-v5:
  env_wrapper:
    - sb3_mrf.shaping_sets.PotentialShaping:
        potential: sb3_mrf.shaping_sets.hopper_potential
        gamma: 0.99
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  learning_starts: 10000
  policy_kwargs: "dict(net_arch=[256, 256])"
