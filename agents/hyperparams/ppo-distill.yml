# PPO fine-tuned by RL from a distillation start (agents.train's warm_start; not an rl-zoo3 file).
# As ppo-finetune.yml, but the actor first imitates a learned policy, the planar ppo-jax
# (agents/pretrained/ppo-jax-planar.npz, trained from scratch on the JAX twin), by DAgger, and it
# sees the same last 4 observations side by side as that policy does (the wind shows only in how
# the lateral speed changes).
SoftLandingPlanar-v0:
  n_envs: 8
  n_timesteps: !!float 1.5e5
  policy: 'MlpPolicy'
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  gamma: 0.999
  gae_lambda: 0.95
  learning_rate: lin_1e-4
  clip_range: 0.1
  ent_coef: 0.0
  max_grad_norm: 0.5
  normalize: false
  frame_stack: 4
  policy_kwargs:
    log_std_init: -2.0
    net_arch:
      pi: [128, 128]
      vf: [128, 128]
  env_wrapper: agents.wrappers.LitThrottle
  env_kwargs:
    dispersion_scale: 3.0
    fuel_penalty: 0.01
    lateral_speed_penalty: 3.0
    miss_penalty: 0.2
  warm_start:
    imitation:
      teacher: ppo-jax
      episodes: 300
      dagger_rounds: 5
      epochs: 6
      dispersion_scale: 3.0
      fit_space: raw
    freeze_actor_steps: 50000
