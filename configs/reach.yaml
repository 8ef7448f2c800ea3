description: Reach a target point drawn from the seed (a cone of 45 deg ahead of the port, x 0.25-0.7 m) with the body following the tip, physics in water; the reference is the exact tip-following of a least-bending plan to the target.
env_id: cdslm_gym/Reach-v0
env_kwargs:
  backend: mujoco
  target_x_range: [0.25, 0.7]
  target_tolerance: 0.005   # m
