algo: ppo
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
  n_timesteps: 300000.0
  policy: MlpPolicy
  n_envs: 4
  normalize: true
  n_steps: 64
  batch_size: 256
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 3.0e-05
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: dict(log_std_init=-3.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))
  zero_init_action: true
normalize:
  gamma: 0.99
n_envs: 64
seed: 2
timesteps: 300000
device: cpu
vec_env: batched
eval_freq: 0
eval_episodes: 3
save_freq: 100000
n_threads: 1
versions:
  python: 3.11.7
  cdslm_gym: 0.1.0
  stable_baselines3: 2.9.2
  torch: 2.13.0+cpu
  gymnasium: 1.4.0
  mujoco: 4.1.0
  numpy: 2.4.6
command: /root/.pyenv/versions/3.11.7/bin/python -m agents.train --algo ppo --config
  configs/tipfollow_residual_tip_dr.yaml --vec-env batched --n-envs 64 --params n_steps:64
  batch_size:256 zero_init_action:true learning_rate:3e-5 n_epochs:5 'policy_kwargs:dict(log_std_init=-3.0,
  net_arch=dict(pi=[64, 64], vf=[64, 64]))' --timesteps 300000 --seed 2 --eval-freq
  0 --save-freq 100000 --no-progress --out wip-runs/s14/runs/tip-s2
created: '2026-12-22T14:24:37'
status: complete
trained_timesteps: 303104
wall_time_s: 970.771
episodes: 2368
