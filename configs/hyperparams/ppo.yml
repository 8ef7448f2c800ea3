# PPO hyperparameters for the cdslm_gym envs, in the RL Baselines3 Zoo format (top-level keys
# are env ids). Read by `python -m agents.train --algo ppo` and by
#   python -m rl_zoo3.train --gym-packages cdslm_gym --algo ppo --env cdslm_gym/TipFollow-v0 \
#       --conf-file configs/hyperparams/ppo.yml [--env-kwargs backend:"'kinematic'"]
# Starting points, not tuned by a search beyond the few runs noted below: 4 envs x 512
# steps per rollout, observations and rewards normalised (the observation mixes rad, m and
# rad/s; tip errors are mm).
# env_kwargs is left out: the env's own defaults (or --config / --env-kwargs) apply.
# An entry <env id>@kinematic is used by agents/train.py for the kinematic backend instead
# of the plain one (python -m rl_zoo3.train reads the plain entries only).
#
# The physics: log_std_init -1, an initial action noise of 0.37 (in the normalised action).
# At -2, 300 k steps of PPO in the physics reached 87 mm (seed 0, 67% of the spiral) and
# 17 mm tip RMSE (seed 1), against 15 mm at -1 (seed 0).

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
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

cdslm_gym/ObstacleCourse-v0: &obstacle
  <<: *tipfollow
  n_timesteps: !!float 5e5

# Reach: TipFollow's settings, not tuned yet.
cdslm_gym/Reach-v0: &reach
  <<: *tipfollow

# The kinematic backend: log_std_init -2 (noise 0.14). At -1 the noise on the terminal
# commands walks the tip off the path (every follower replays it): 200 k steps on the
# spiral left PPO at 13.2 and 11.0 mm tip RMSE (seeds 0 and 1), at -2 at 2.9 and 4.4 mm.
cdslm_gym/TipFollow-v0@kinematic: &kinematic
  <<: *tipfollow
  policy_kwargs: "dict(log_std_init=-2.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

# ObstacleCourse, kinematic: a smaller step as well. At log_std_init -1 the noise walks the
# body into the 10 mm clearance (in training nearly every episode ends in a collision) and
# 20 new courses are cleared 7-14 times; at -2 with learning rate 1e-4 (two seeds, 400 k
# steps on num_courses=200, checked every 100 k) 20 and 19 times at 300 k steps, fewer later.
cdslm_gym/ObstacleCourse-v0@kinematic: &obstacle_kinematic
  <<: *kinematic
  n_timesteps: !!float 3e5
  learning_rate: !!float 1e-4

cdslm_gym/Reach-v0@kinematic: &reach_kinematic
  <<: *kinematic

# -v1 (the tensioned drive at the paper's 0.16 s period): -v0's settings, but for
# TipFollow the initial noise of the residual configs (configs/tipfollow_residual*.yaml):
# log_std_init -2 (0.14 of a +-1 correction). 100 k steps of residual_full on the
# integral peer, randomized physics, seed 0: the training episodes' median tip RMSE
# 7.2-8.6 mm at -2 against 11.7-13.6 mm at -1 (the noise itself moves the tip).
cdslm_gym/TipFollow-v1:
  <<: *tipfollow
  n_timesteps: !!float 3e5
  policy_kwargs: "dict(log_std_init=-2.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

# ObstacleCourse-v1: the residual config's noise as TipFollow-v1's
# (configs/obstacle_course_residual_dr.yaml).
cdslm_gym/ObstacleCourse-v1:
  <<: *obstacle
  n_timesteps: !!float 2e5
  policy_kwargs: "dict(log_std_init=-2.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

cdslm_gym/Reach-v1:
  <<: *reach

cdslm_gym/TipFollow-v1@kinematic:
  <<: *kinematic

cdslm_gym/ObstacleCourse-v1@kinematic:
  <<: *obstacle_kinematic

cdslm_gym/Reach-v1@kinematic:
  <<: *reach_kinematic
