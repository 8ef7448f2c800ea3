# SAC hyperparameters for the cdslm_gym envs, in the RL Baselines3 Zoo format (top-level keys
# are env ids). Read by `python -m agents.train --algo sac` and by
#   python -m rl_zoo3.train --gym-packages cdslm_gym --algo sac --env cdslm_gym/TipFollow-v0 \
#       --conf-file configs/hyperparams/sac.yml [--env-kwargs backend:"'kinematic'"]
# Starting points from the zoo's MuJoCo settings, not tuned by a search. Observations are
# normalised (rad, m and rad/s side by side; tip errors are mm), rewards are not: the replay
# buffer keeps raw rewards and the per-step reward is already O(1).

cdslm_gym/TipFollow-v0: &tipfollow
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  n_envs: 1
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  ent_coef: 'auto'
  policy_kwargs: "dict(net_arch=[256, 256])"

cdslm_gym/ObstacleCourse-v0: &obstacle
  <<: *tipfollow
  n_timesteps: !!float 3e5

# Reach: TipFollow's settings, not tuned yet.
cdslm_gym/Reach-v0: &reach
  <<: *tipfollow

# -v1 (the tensioned drive at the paper's 0.16 s period): -v0's settings for a start.
cdslm_gym/TipFollow-v1:
  <<: *tipfollow

cdslm_gym/ObstacleCourse-v1:
  <<: *obstacle

cdslm_gym/Reach-v1:
  <<: *reach
