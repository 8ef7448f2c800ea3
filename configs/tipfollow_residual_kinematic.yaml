description: >-
  Residual control on the exact baseline (action_mode residual_full, residual_base exact),
  the whole body observed, random smooth paths from a set of 1,000 (num_paths), the
  kinematic backend of -v1 (the joints are where commanded): the exact solution is already
  right, so what the agent must learn is to leave it alone. residual_scale 0.01 (a +-1
  correction moves a joint by 0.08 deg): PPO's deterministic correction is not zero after
  training, and the tip error it leaves scales with the correction's range (1.6 mm at
  0.25, 0.41 mm at 0.05, 0.05 mm at 0.01; docs/results.md). Trained with
  python -m agents.train --algo ppo --config configs/tipfollow_residual_kinematic.yaml
  --params zero_init_action:true
  "policy_kwargs:dict(log_std_init=-3.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
  --timesteps 100000 --seed 0
env_id: cdslm_gym/TipFollow-v1
env_kwargs:
  backend: kinematic
  random_path: true
  num_paths: 1000
  action_mode: residual_full
  residual_scale: 0.01
  observe_body: true
