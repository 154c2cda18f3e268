# PPO hyperparameters of experiments/train_residual.py, in rl_zoo3's layout (env id -> settings; the keys
# as in hyperparams.yml: n_timesteps, n_envs, env_kwargs, the rest goes to the algorithm's constructor).
#
# Residual-v0's keywords are documented in pf_gym/rl/residual.py. --task replaces the plant, the
# disturbances, the start and the episode seeds by the task's (pf_gym.bench.theta_eval.theta_env_kwargs
# plus its training seeds); the entry below is on model-mismatch already, so that rl_zoo3 trains
# on the same episodes:
#   python -m rl_zoo3.train --algo ppo --env pf_gym/Residual-v0 --gym-packages pf_gym \
#       --conf-file experiments/hyperparams_residual.yml
# (rl_zoo3 uses its own vectorized envs; experiments/train_residual.py runs the rows in one batch).

# the residual of the paper's law on model-mismatch: a force correction of at most 1 N (the task's
# ±30 % mass at the fast profile's accelerations on the track is ≈ 1.6 N), a torque correction of at
# most 0.01 N·m, a decision every 0.02 s (10 control periods), the base at the task's leaderboard
# settings (the untuned "pose-following", fast profile). Two keys are the script's, not PPO's (rl_zoo3
# reads `normalize` the same way): zero_init (the policy's output layer starts at zero, so the untrained
# policy is the base law exactly) and normalize (VecNormalize of the reward only: the failure charge,
# 100 s per decision period, is thousands of times a step's reward; the observation stays raw, as the
# harness controller gives it, so no statistics are needed at evaluation). An earlier entry (2 N,
# 0.02 N·m, learning rate 3e-4, no zero start, no normalisation) lost to the law: 33.14 [17.50, 48.78]
# with 3/32 failures at 500k steps.
pf_gym/Residual-v0:
  n_timesteps: 600000
  n_envs: 16
  policy: MlpPolicy
  n_steps: 256
  batch_size: 1024
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  zero_init: true
  normalize: {norm_obs: false, norm_reward: true}
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.5
  env_kwargs:
    reference: track
    dt: 0.002
    max_time: 60.0
    disturbances:
      - {type: model_mismatch, mass_range: [0.7, 1.3], inertia_range: [0.7, 1.3]}
    random_start: false
    plant_options: {substeps: 1, theta_tolerance: 0.001, tube_radius: 0.3, arrival_radius: 0.1}
    episode_seeds: {first: 0, count: 1000}
    base: pose-following
    base_params: {profile: fast}
    force_bound: 1.0
    torque_bound: 0.01
    decision_period: 0.02
