# PPO for SoftLandingHard-v0 (ignition delay and engine lag, noisy sensors one cycle late),
# fine-tuned by RL from an imitation start (agents.train's warm_start; not an rl-zoo3 file).
# The observation is partial, so the policy sees the last frame_stack observations side by side
# (SB3's VecFrameStack). The actor first imitates baselines.filtered_guidance (DAgger, agents.bc),
# under StartedThrottle: keyed on the ignitions left, since the flow reads 0 during the delay.
SoftLandingHard-v0:
  n_envs: 8
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  frame_stack: 8
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  gamma: 0.999
  gae_lambda: 0.95
  learning_rate: lin_3e-5
  clip_range: 0.1
  ent_coef: 0.0
  max_grad_norm: 0.5
  normalize: false
  policy_kwargs:
    log_std_init: -2.0
    net_arch:
      pi: [64, 64]
      vf: [64, 64]
  env_wrapper: agents.wrappers.StartedThrottle
  env_kwargs:
    dispersion_scale: 3.0
    fuel_penalty: 0.03
  warm_start:
    imitation:
      episodes: 300
      dagger_rounds: 6
      epochs: 6
      dispersion_scale: 3.0
    freeze_actor_steps: 100000
