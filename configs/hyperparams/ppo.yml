# PPO hyperparameters for the cdslm_gym envs, in the RL Baselines3 Zoo format (top-level keys
# are env ids). Read by `python -m agents.train --algo ppo` and by
#   python -m rl_zoo3.train --gym-packages cdslm_gym --algo ppo --env cdslm_gym/TipFollow-v0 \
#       --conf-file configs/hyperparams/ppo.yml [--env-kwargs backend:"'kinematic'"]
# Starting points, not tuned by a search beyond the few runs noted below: 4 envs x 512
# steps per rollout, observations and rewards normalised (the observation mixes rad, m and
# rad/s; tip errors are mm).
# log_std_init -2: an initial action noise of 0.14. At -1 (0.37) the noise on the terminal
# commands walks the tip off the path: 200 k steps on the spiral (kinematic) left PPO at
# 11-13 mm tip RMSE, at -2 at 2.9-4.4 mm (seeds 0 and 1).
# env_kwargs is left out: the env's own defaults (or --config / --env-kwargs) apply.

cdslm_gym/TipFollow-v0: &tipfollow
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  n_envs: 4
  normalize: true
  n_steps: 512
  batch_size: 128
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-2.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

# ObstacleCourse: a smaller step as well. At log_std_init -1 the noise walks
# the body into the 10 mm clearance (in training nearly every episode ends in a collision)
# and 20 new courses are cleared 7-14 times; at -2 with learning rate 1e-4 (two seeds, 400 k
# steps on num_courses=200, checked every 100 k) 20 and 19 times at 300 k steps, fewer later.
cdslm_gym/ObstacleCourse-v0:
  <<: *tipfollow
  n_timesteps: !!float 3e5
  learning_rate: !!float 1e-4
