description: >-
  Residual control on the integral peer (action_mode residual_full, residual_base
  integral, residual_scale 0.25), the whole body observed, a random smooth path per reset,
  the -v0 physics (the untensioned pair drive at a 20 ms period) in water, nominal (no
  randomization): the second physics row of the learning results.
env_id: cdslm_gym/TipFollow-v0
env_kwargs:
  backend: mujoco
  random_path: true
  action_mode: residual_full
  residual_base: integral
  observe_body: true
