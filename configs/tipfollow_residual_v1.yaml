description: >-
  Residual control on the exact baseline (action_mode residual_full, residual_base exact:
  a correction of the feed and all 2n joint commands), the whole body observed, random
  smooth paths from a set of 1,000 (num_paths), the default physics of -v1 (tensioned
  drive with its load feed-forward, the paper's 0.16 s period), not randomized: what is
  left of the baseline's error there is lag (0.29 mm on the held-out suite, 0.71 mm on the
  spiral), which a correction that leads the command can take up. residual_scale 0.01 (a
  +-1 correction moves a joint by 0.08 deg): at larger scales the trained correction's own
  error (0.4 mm at 0.05 in the kinematic backend) would exceed what there is to win.
  Trained with python -m agents.train --algo ppo --config configs/tipfollow_residual_v1.yaml
  --vec-env batched --n-envs 64 --params n_steps:64 batch_size:256 zero_init_action:true
  "policy_kwargs:dict(log_std_init=-3.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
  --timesteps 300000 --seed S; evaluate with
  python -m agents.evaluate --model RUN --suite heldout
env_id: cdslm_gym/TipFollow-v1
env_kwargs:
  backend: mujoco
  random_path: true
  num_paths: 1000
  action_mode: residual_full
  residual_scale: 0.01
  observe_body: true
