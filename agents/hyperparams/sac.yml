SoftLanding-v0:
  n_envs: 8
  n_timesteps: !!float 6e6
  policy: 'MlpPolicy'
  learning_rate: lin_1e-3
  buffer_size: 300000
  batch_size: 256
  learning_starts: 5000
  gamma: 0.995
  tau: 0.01
  train_freq: 8
  gradient_steps: 2
  ent_coef: 'auto'
  normalize: false
  policy_kwargs:
    net_arch: [64, 64]
  callback:
    - agents.callbacks.InitialActionBias:
        bias: -2.5
  env_wrapper: agents.wrappers.LitThrottle
  env_kwargs:
    dispersion_scale: 2.0
