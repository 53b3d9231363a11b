# SAC fine-tuned by RL from a distillation start (agents.train's warm_start; not an rl-zoo3 file).
# As sac-finetune.yml's planar entry, but the actor first imitates a learned policy, the planar
# ppo-jax (agents/pretrained/ppo-jax-planar.npz, trained from scratch on the JAX twin), by DAgger,
# and it sees the same last 4 observations side by side as that policy does.
SoftLandingPlanar-v0:
  n_envs: 8
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  learning_rate: lin_1e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 0
  gamma: 0.999
  tau: 0.01
  train_freq: 8
  gradient_steps: 4
  n_steps: 16
  ent_coef: 0.001
  normalize: false
  frame_stack: 4
  policy_kwargs:
    net_arch: [128, 128]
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
      dagger_rounds: 4
      epochs: 6
      dispersion_scale: 3.0
      eval_episodes: 200
    freeze_actor_steps: 25000
    actor_log_std: -1.5
    behavior_penalty: 100.0
    actor_lr_scale: 0.1
