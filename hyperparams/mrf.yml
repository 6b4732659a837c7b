# MRF hyperparameters for the RL Zoo: `rl_zoo3 train --algo mrf --env <id>` reads this file by default.
#
# Starting points from the zoo's own SAC configs (hyperparams/sac.yml of rl_zoo3 2.9), adapted to MRF:
# each auxiliary component is one SAC learner, so gradient steps cost about (n_shaping + 1) times SAC's.
# Every entry runs MRF's default (transfer: 'guided'; docs/mrf.md, "Transfer"); an entry's `transfer:` dict changes
# TransferConfig fields of it. Add --hyperparams transfer:"'paper'" for the paper's form, where kl_coef (Eq. 8's KL
# weight) is also an option.
# Knobs MRF adds to SAC: reg_coef (Eq. 5 regulariser weight, 0 = "basic MRF"), fusion ("q" or
# "advantage"), original_reward_auxiliary (an extra f = 0 component), critic_diversity_coef (EDAC term); under the
# default, reg_coef and fusion feed the lambda diagnostics and the shaping report, not pi_o.
# MRF needs shaping rewards in info: the shipped envs emit them, the zoo's standard tasks get them from
# an env_wrapper of sb3_mrf.shaping_sets.
# Every entry logs lambda, similarity and temperatures per component (sb3_mrf.LambdaLoggerCallback).
# Tune one with: rl_zoo3 train --algo mrf --env <id> -optimize --n-trials 50 --storage logs/mrf.log

# ---------------------------------------------------------------- envs shipped with sb3-mrf

# Sec. 4.1 chain: 10-step episodes, 3 shaping terms (approach, leave_left, away). Tiny task, tiny nets.
# Discrete actions (MRF's SAC-Discrete variant).
RandomWalk-v0:
  n_timesteps: !!float 1e4
  policy: 'MlpPolicy'
  callback: sb3_mrf.LambdaLoggerCallback
  learning_rate: !!float 1e-3
  buffer_size: 10000
  batch_size: 64
  learning_starts: 200
  gamma: 0.99
  # reg_coef 10: Eq. 8's gradient on lambda is 10-100x the penalty's at Q values near 100, so the adverse "away"
  # term is ruled out only with a strong regulariser. Probes, seeds 0-9, 5k steps: with 0.1 and 1 "away" kept
  # 0.14-0.84 of lambda at the start on most seeds; 10 left it below 0.1 on 10/10 (goal 9/10), 30 on 7/10 (goal 8/10)
  # (all with auto target entropy; with 0.15, below, and 10k steps: 5 gave 6/10 and goal 8/10, 20 8/10 and goal 8/10)
  reg_coef: 10.0
  # target_entropy 0.15 nats (auto is 0.5 log 2 = 0.35): the best policy here is deterministic, and with auto SAC's
  # temperature overshoots (alpha 5-10 at 2.5k steps) until wandering is worth more than the goal. In the harness,
  # seeds 0-9, 0.15 reached the goal on 10/10 and left away below 0.1 on 7/10 at both 5k and 10k steps; auto gave
  # 9/10 and 10/10 at 5k, 6/10 and 6/10 at 10k (docs/experiments.md, "The results page at e3d1702")
  target_entropy: 0.15
  policy_kwargs: "dict(net_arch=[64, 64])"

# Sec. 4.2 gridworld: 200-step episodes, 5 shaping terms (one badly scaled, count_norm). Discrete actions.
# The paper trains for 1M update steps; 200k here (a 200k MRF_7 run took 45 min on 2 cores), where nothing ate in any
# run, while a tabular Q-learner with an optimistic start eats within 43k; DQN on r_o + singh_optimal did not in 1M
# (benchmarks/hungry_thirsty_exploration.py).
HungryThirsty-v0:
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  # A sixth term, count-based novelty beta / sqrt(N(s')): no method ate in 200k steps without an exploration bonus.
  env_wrapper: [{sb3_mrf.shaping_sets.CountNoveltyShaping: {beta: 1.0}}]
  # Segments of 20 steps, also for the auxiliaries: a meal needs one policy that drinks and, soon after, another
  # that walks to the food and eats, and no term's policy does both before a meal. With auxiliaries acting to the
  # end of the episode (MRF's default) the first meal came after 154-180k steps on 2 of 3 seeds and never on the
  # third; with these segments it came within 5.6-16.6k steps on 5/5 seeds, and pi_o ate from 40-60k on
  # (docs/experiments.md, "The results page at e3d1702")
  transfer: {segment_length: 20, auxiliary_segment_length: 20}
  callback: sb3_mrf.LambdaLoggerCallback
  learning_rate: !!float 3e-4
  buffer_size: 200000
  batch_size: 128
  learning_starts: 1000
  gamma: 0.99
  # advantage fusion is scale-free, which matters with count_norm's values of up to 1e4 per step
  fusion: 'advantage'
  original_reward_auxiliary: True
  # a one-hot 6x6 grid needs no [256, 256]: with [64, 64] a 20k-step MRF_5 run took 214 s here, evaluations included
  policy_kwargs: "dict(net_arch=[64, 64])"

# Sec. 4.3 Mountain Car, sparse +100 at the goal, 2 distance shaping terms: approach and the adverse away (Eq. 10's
# r1 and r3). From the zoo's SAC MountainCarContinuous-v0 (gamma 0.9999, batched updates, fixed ent_coef 0.1), less
# gSDE. Neither term's own policy swings up by itself, so it explores with the OU noise of the zoo's TD3/DDPG entries
# for this task (sigma 0.5). A third term, count-based novelty on a (position, velocity) grid of 18 x 14 cells:
# neither paper term rewards the swing, and the goal waited on the exploration noise. With the old default (with
# the evaluated guide, since deleted), 10 seeds at 20k steps: pi_o solved 10/10, and the report called away adverse on 10/10
# (docs/experiments.md, "The results page at e3d1702"). On -v0, whose away was r2: 10/10 with the novelty term, 8/10 without.
# Advantage fusion: on -v0 the raw-Q fusion's lambda sat on the always-positive away where the car climbs (in the
# paper's form, benchmark, 20k steps: pi_o solved 7/10 seeds with it, 2/10 with fusion 'q', on the paper's two
# terms, with kl_coef 100; the paper's methods in the benchmark leave the novelty term out).
MountainCarContinuousShaped-v1:
  env_wrapper: [{sb3_mrf.shaping_sets.CountNoveltyShaping: {beta: 1.0, bin_size: [0.1, 0.01]}}]
  n_timesteps: !!float 5e4
  policy: 'MlpPolicy'
  callback: sb3_mrf.LambdaLoggerCallback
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
  reg_coef: 1.0
  fusion: 'advantage'
  policy_kwargs: "dict(net_arch=[64, 64])"

# Sec. 4.3 Lunar Lander with gymnasium's dense shaping moved out of r_o into 4 components, shipped as their sum, the
# only term (sb3_mrf.wrappers.SummedShapingTerm): its auxiliary is SAC on gymnasium's dense reward, and pi_o learns
# the sparse r_o beside it. The four terms as four auxiliaries never landed in 50k steps, at [64, 64] or [256, 256],
# since no single term's policy lands; the sum did, and over 10 seeds at [64, 64] ended at -123.3 against summed
# shaping's -130.1 and SAC on r_o's -145.3, with a lower AUC (docs/experiments.md, "Lunar Lander at 50k steps"). The
# zoo's SAC LunarLanderContinuous-v3 otherwise, with [64, 64] nets: the sum landed there as often as at SAC's
# [256, 256] (3 of 5 seeds each), at about half the cost. The paper's methods of the benchmark keep the four terms.
# Measured with the evaluated guide, retired since (it played uncounted evaluation episodes): the confirmation
# runs measure this entry as it is now. Q_o's own horizon (target_gamma 0.999, -111.7 over the same seeds) went
# with the option: it broke Eq. 8's one discount for one env (docs/experiments.md names the commit).
LunarLanderContinuousSparse-v3:
  env_wrapper: [{sb3_mrf.wrappers.SummedShapingTerm: {keep_terms: False}}]
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  callback: sb3_mrf.LambdaLoggerCallback
  batch_size: 256
  learning_rate: lin_7.3e-4
  buffer_size: 1000000
  ent_coef: 'auto'
  gamma: 0.99
  tau: 0.01
  learning_starts: 10000
  reg_coef: 1.0
  policy_kwargs: "dict(net_arch=[64, 64])"

# Sec. 4.3 Hopper, r_o unchanged, its reward terms (forward, healthy, ctrl) as 3 components.
# The zoo's SAC Hopper defaults (learning_starts 10k, [256, 256]), with the paper's EDAC option:
# 5 critics per component and EDAC's diversity term (An et al. 2021), against out-of-distribution actions.
# With the old default (with the evaluated guide) at 10k steps, 3 seeds: final IQM 301.0 with the ensemble, 255.1 with SAC's 2 critics (below SAC
# on r_o, 281.0), at about 2.9x the 2-critic run's wall time (docs/experiments.md, "What Hopper's ensemble buys").
HopperShaped-v5:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  callback: sb3_mrf.LambdaLoggerCallback
  learning_starts: 10000
  reg_coef: 1.0
  critic_diversity_coef: 1.0
  policy_kwargs: "dict(net_arch=[256, 256], n_critics=5)"

# ---------------------------------------------------------------- the zoo's standard continuous tasks

# Shaping: upright, still, effort (Pendulum's cost terms, rescaled). The zoo's SAC config (lr 1e-3);
# 2e4 steps as SAC, smaller nets since 4 actor-critics train per step.
Pendulum-v1:
  env_wrapper: sb3_mrf.shaping_sets.PendulumShaping
  n_timesteps: 20000
  policy: 'MlpPolicy'
  callback: sb3_mrf.LambdaLoggerCallback
  learning_rate: !!float 1e-3
  reg_coef: 1.0
  policy_kwargs: "dict(net_arch=[64, 64])"

# Shaping: speed (the swing's energy: its own policy reaches the goal) and approach (the distance trap).
# As MountainCarContinuousShaped-v1 above, 2e4 steps. With the old default (with the evaluated guide), 10 seeds: 90
# or more on 10/10; without it, with mid-episode takeovers, 9/10; with whole-episode turns (the default since dadcb0f)
# 2/10: about 20 episodes leave the speed policy one or two (docs/results.md, "Frozen for confirmation"). In the
# paper's form (transfer: 'paper')
# pi_o did not follow the speed policy, which scored 93-98 while pi_o stayed at 0, unless kl_coef was 100
# (docs/mrf.md).
MountainCarContinuous-v0:
  env_wrapper: sb3_mrf.shaping_sets.MountainCarContinuousShaping
  n_timesteps: !!float 2e4
  policy: 'MlpPolicy'
  callback: sb3_mrf.LambdaLoggerCallback
  learning_rate: !!float 3e-4
  buffer_size: 50000
  batch_size: 512
  ent_coef: 0.1
  train_freq: 32
  gradient_steps: 32
  gamma: 0.9999
  tau: 0.01
  learning_starts: 0
  reg_coef: 1.0
  policy_kwargs: "dict(net_arch=[64, 64])"

# Shaping: position, velocity, angle, legs (gymnasium's potential terms as values; r_o keeps its shaping).
# The zoo's SAC config with [256, 256] nets.
LunarLanderContinuous-v3:
  env_wrapper: sb3_mrf.shaping_sets.LunarLanderContinuousShaping
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  callback: sb3_mrf.LambdaLoggerCallback
  batch_size: 256
  learning_rate: lin_7.3e-4
  buffer_size: 1000000
  ent_coef: 'auto'
  gamma: 0.99
  tau: 0.01
  learning_starts: 10000
  reg_coef: 1.0
  policy_kwargs: "dict(net_arch=[256, 256])"

# Shaping: forward velocity, upright torso, ctrl cost. The zoo's SAC Hopper defaults.
Hopper-v5:
  env_wrapper: sb3_mrf.shaping_sets.HopperShaping
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  callback: sb3_mrf.LambdaLoggerCallback
  learning_starts: 10000
  reg_coef: 1.0
  policy_kwargs: "dict(net_arch=[256, 256])"
