description: >-
  Residual control on the exact baseline (action_mode residual_full, residual_base exact),
  the whole body observed, a random smooth path per reset, the kinematic backend of -v1
  (the joints are where commanded): the exact solution is already right, so what the
  agent must learn is to leave it alone.
env_id: cdslm_gym/TipFollow-v1
env_kwargs:
  backend: kinematic
  random_path: true
  action_mode: residual_full
  observe_body: true
