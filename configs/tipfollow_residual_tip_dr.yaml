description: >-
  Residual control on the tip peer (action_mode residual_full, residual_base tip: a
  correction of the feed and all 2n joint commands, residual_scale 0.25, added to the
  tip peer's command - the tube peer, which also commands the sections in the guide tube
  back to straight (command_tube), with its setpoints shifted by an integral of the
  tip's error), the whole body observed (observe_body), random
  smooth paths from a set of 1,000 (num_paths), the default physics of -v1 (tensioned
  drive, the paper's 0.16 s period) in water with the default domain randomization
  (current up to 0.3 m/s, tip payload up to 0.2 kg, density, cable stiffness, joint
  damping and friction, pretension). Train on 64 batched arms:
  --vec-env batched --n-envs 64 --params n_steps:64 batch_size:256 zero_init_action:true.
  Evaluate on the held-out suite with the same randomization (fixed draws from the
  reserved seeds): python -m agents.evaluate --model RUN --suite heldout
env_id: cdslm_gym/TipFollow-v1
env_kwargs:
  backend: mujoco
  random_path: true
  num_paths: 1000
  randomize: default
  action_mode: residual_full
  residual_base: tip
  command_tube: true
  residual_scale: 0.25
  observe_body: true
