algo: ppo
method: distilled
env:
  env_id: cdslm_gym/ObstacleCourse-v1
  env_kwargs:
    backend: mujoco
    course_clearance: 0.01
    course_physics: true
    randomize: false
    action_mode: residual_full
    residual_base: retimed
    command_tube: false
    residual_scale: 0.01
    observe_body: true
    observe_feed_remaining: true
hyperparams:
  policy: MlpPolicy
  policy_kwargs: dict(log_std_init=-3.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))
normalize:
  norm_obs: true
  norm_reward: false
distill:
  episodes: 400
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
  - 200399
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
command: /root/.pyenv/versions/3.11.7/bin/python -m agents.distill --config configs/obstacle_course_residual_tube_dr.yaml
  --env-kwargs randomize:off residual_base:retimed command_tube:false residual_scale:0.01
  observe_feed_remaining:true --episodes 400 --rounds 2 --seed 2 --workers 2 --out
  wip-runs/s17/ocfr-s2
created: '2026-12-24T09:38:17'
status: complete
trained_timesteps: 1056000
wall_time_s: 982.459
episodes: 800
