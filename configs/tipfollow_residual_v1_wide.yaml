description: >-
  The distilled controller's config on the nominal -v1 physics, with random paths wide
  enough to hold the paper's spiral's envelope: a correction (action_mode residual_full,
  residual_scale 0.01) of the retimed peer's command (residual_base retimed), the whole
  body observed, random smooth paths from a set of 1,000 (num_paths) drawn with
  path_options max_initial_angle 1.0 rad (57 deg; the default 35), max_heading 1.4 rad
  (80 deg; 70) and max_turn 0.7 rad per 0.1 m (40 deg; 30). The spiral (Eq. 12) leaves the
  port at 51 deg, turns 39 deg in its first 0.1 m and reaches 75 deg: outside the default
  paths, inside these; it is never a training path (the set's paths are random walks, and
  evaluation runs it from a reserved seed). Trained with
  python -m agents.distill --config configs/tipfollow_residual_v1_wide.yaml --episodes 600
  --rounds 2 --seed S --workers 2; evaluate with
  python -m agents.evaluate --model RUN --suite heldout (the suite's random paths keep the
  default shape) and --path cdslm_gym.core.paths:spiral_path --seed 10000200 --episodes 1.
env_id: cdslm_gym/TipFollow-v1
env_kwargs:
  backend: mujoco
  random_path: true
  num_paths: 1000
  path_options:
    max_initial_angle: 1.0
    max_heading: 1.4
    max_turn: 0.7
  action_mode: residual_full
  residual_base: retimed
  residual_scale: 0.01
  observe_body: true
