# SAC hyperparameters of the training scripts (rl_zoo3's layout, as hyperparams.yml for PPO).

pf_gym/ThetaPolicy-v0:
  n_timesteps: 60000
  n_envs: 4
  policy: MlpPolicy
  learning_rate: 3.0e-4
  buffer_size: 200000
  learning_starts: 2000
  batch_size: 256
  gamma: 0.99
  tau: 0.01
  train_freq: 4
  gradient_steps: 1
  policy_kwargs:
    net_arch: [64, 64]
  env_kwargs:
    reference: track
    dt: 0.002
    max_time: 90.0
    disturbances: []
    random_start: {radius: 0.05, max_angle: 0.1, theta: [0.0, 0.0]}
    plant_options: {substeps: 1, theta_tolerance: 0.001, force_limit: 1.5, torque_limit: 0.08,
                    tube_radius: 0.3, arrival_radius: 0.1}
    preview: true
    v_range: [0.01, 0.15]
    decision_period: 0.1

pf_gym/PoseFollowing-v0:
  n_timesteps: 100000
  n_envs: 4
  policy: MlpPolicy
  learning_rate: 3.0e-4
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  gamma: 0.995
  tau: 0.01
  train_freq: 4
  gradient_steps: 1
  policy_kwargs:
    net_arch: [128, 128]
  env_kwargs:
    reference: sine
    dt: 0.003
    max_time: 30.0
    disturbances:
      - {type: random_pulse, start: [0.1, 0.9], duration: [0.02, 0.1], force_magnitude: [0.0, 6.0],
         torque_magnitude: [0.0, 0.02], window: theta, planar: true}
