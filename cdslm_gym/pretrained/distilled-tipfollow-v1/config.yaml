algo: ppo
method: distilled
env:
  env_id: cdslm_gym/TipFollow-v1
  env_kwargs:
    backend: mujoco
    random_path: true
    num_paths: 1000
    action_mode: residual_full
    residual_scale: 0.01
    observe_body: true
    residual_base: retimed_tip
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
command: /root/.pyenv/versions/3.11.7/bin/python -m agents.distill --config configs/tipfollow_residual_v1.yaml
  --env-kwargs residual_base:retimed_tip --episodes 600 --rounds 2 --seed 0 --workers
  1 --out wip-runs/s18/rt-s0
created: '2026-12-24T10:51:56'
status: complete
trained_timesteps: 1500000
wall_time_s: 1551.107
episodes: 1200
