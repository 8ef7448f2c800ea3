algo: ppo
method: distilled
env:
  env_id: cdslm_gym/TipFollow-v1
  env_kwargs:
    backend: mujoco
    random_path: true
    num_paths: 1000
    randomize: default
    action_mode: residual_full
    residual_base: tip
    command_tube: true
    residual_scale: 0.25
    observe_body: true
hyperparams:
  policy: MlpPolicy
  policy_kwargs: dict(log_std_init=-3.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))
normalize:
  norm_obs: true
  norm_reward: false
distill:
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
  workers: 1
  reset_seeds:
  - 0
  - 599
  output_scales:
  - 0.25
  - 0.5
  - 0.75
  - 1.0
  output_scale: 0.5
  validation_seeds:
  - 50000
  - 50015
  validation:
  - output_scale: 0.25
    tip_rmse_mm: 2.21546641696228
    collisions: 0
  - output_scale: 0.5
    tip_rmse_mm: 2.1419474147972912
    collisions: 0
  - output_scale: 0.75
    tip_rmse_mm: 2.1451613713087414
    collisions: 0
  - output_scale: 1.0
    tip_rmse_mm: 2.39076844170219
    collisions: 0
seed: 0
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
command: /root/.pyenv/versions/3.11.7/bin/python -m agents.distill --config configs/tipfollow_residual_tip_dr.yaml
  --episodes 600 --rounds 2 --seed 0 --workers 1 --output-scales 0.25 0.5 0.75 1 --validation-episodes
  16 --out wip-runs/s18/drs-s0
created: '2026-12-24T11:50:04'
status: complete
trained_timesteps: 1500000
wall_time_s: 2533.736
episodes: 1200
