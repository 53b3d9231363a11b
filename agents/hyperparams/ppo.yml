SoftLanding-v0:
  n_envs: 8
  n_timesteps: !!float 6e6
  policy: 'MlpPolicy'
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  gamma: 0.999
  gae_lambda: 0.95
  learning_rate: lin_3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  normalize: false
  policy_kwargs:
    log_std_init: -1.0
    net_arch:
      pi: [64, 64]
      vf: [64, 64]
  env_wrapper: agents.wrappers.LitThrottle
  callback:
    - agents.callbacks.InitialActionBias:
        bias: -1.0
  env_kwargs:
    dispersion_scale: 2.0
    fuel_penalty: 0.01
    bonus_speed_scale: 6.0

# The planar family: the v0 recipe's shape (the engine command through LitThrottle, the engine
# off at the start), with the gimbal and the thrusters as two more actions. A starting point for
# its agents, not a tuned recipe (issue 20 trains them).
SoftLandingPlanar-v0:
  n_envs: 8
  n_timesteps: !!float 5e6
  policy: 'MlpPolicy'
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  gamma: 0.999
  gae_lambda: 0.95
  learning_rate: lin_3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  normalize: false
  policy_kwargs:
    log_std_init: -1.0
    net_arch:
      pi: [128, 128]
      vf: [128, 128]
  env_wrapper: agents.wrappers.LitThrottle
  callback:
    - agents.callbacks.InitialActionBias:
        bias: -1.0
  env_kwargs:
    fuel_penalty: 0.01
    bonus_speed_scale: 6.0
