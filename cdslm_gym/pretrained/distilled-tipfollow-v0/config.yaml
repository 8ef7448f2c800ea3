algo: ppo
method: distilled
env:
  env_id: cdslm_gym/TipFollow-v0
  env_kwargs:
    backend: mujoco
    random_path: true
    action_mode: residual_full
    residual_base: integral
    observe_body: true
hyperparams:
  policy: MlpPolicy
  policy_kwargs: dict(log_std_init=-3.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))
normalize:
  norm_obs: true
  norm_reward: false
distill:
  teacher: mpc
  teacher_kwargs: {}
  episodes: 600
  rounds: 2
  iterations: 10
  gain: 0.2
  net_arch:
  - 64
  - 64
  epochs: 200
  lr: 0.001
  batch_size: 512
  workers: 2
  reset_seeds:
  - 200000
  - 200599
  output_scales:
  - 0.5
  - 0.75
  - 1.0
  output_scale: 1.0
  validation_seeds:
  - 250000
  - 250015
  validation:
  - output_scale: 0.5
    tip_rmse_mm: 11.175135153359548
    collisions: 0
  - output_scale: 0.75
    tip_rmse_mm: 10.083289589031732
    collisions: 0
  - output_scale: 1.0
    tip_rmse_mm: 9.05175249715298
    collisions: 0
  lookahead_periods: 14700000
seed: 2
device: cpu
n_threads: 1
versions:
  python: 3.11.7
  cdslm_gym: 0.1.0
  stable_baselines3: 2.9.2
  torch: 2.13.0+cpu
  gymnasium: 1.4.0
  mujoco: 4.1.0
  numpy: 2.4.6
command: /root/.pyenv/versions/3.11.7/bin/python -m agents.distill --config configs/tipfollow_residual_v0.yaml
  --teacher mpc --episodes 600 --rounds 2 --seed 2 --output-scales 0.5 0.75 1 --out
  wip-runs/s20/mpc600-s2
created: '2026-12-24T16:13:47'
status: complete
trained_timesteps: 150000
wall_time_s: 1439.688
episodes: 1200
