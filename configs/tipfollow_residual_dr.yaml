description: >-
  Residual control (action_mode residual_full, residual_base integral: a correction of the
  feed and all 2n joint commands, residual_scale 0.25, added to the closed-loop integral
  peer's command - the exact baseline plus an integral term on each joint's measured
  error), the whole body observed (observe_body), a random smooth path per reset, the
  default physics of -v1 (tensioned drive, the paper's 0.16 s period) in water with the
  default domain randomization (current up to 0.3 m/s, tip payload up to 0.2 kg, density,
  cable stiffness, joint damping and friction, pretension). Evaluate on the held-out suite
  with the same randomization (fixed draws from the reserved seeds):
  python -m agents.evaluate --model RUN --suite heldout
env_id: cdslm_gym/TipFollow-v1
env_kwargs:
  backend: mujoco
  random_path: true
  randomize: default
  action_mode: residual_full
  residual_base: integral
  observe_body: true
