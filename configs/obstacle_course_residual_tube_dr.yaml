description: >-
  Residual control on the tube peer (action_mode residual_full, residual_base tube,
  command_tube, residual_scale 0.25), the whole body observed, a new confined course (pipe
  bend, plates with holes, cylinder forest) from the seed at every reset, the -v1 physics
  (tensioned drive, 0.16 s) with the default domain randomization (current up to 0.3 m/s,
  tip payload up to 0.2 kg, ...). Train on 64 batched arms:
  --vec-env batched --n-envs 64 --params n_steps:64 batch_size:256 zero_init_action:true.
  Evaluate on 20 new courses of the reserved range:
  python -m agents.evaluate --model RUN --episodes 20 --seed 10000000
env_id: cdslm_gym/ObstacleCourse-v1
env_kwargs:
  backend: mujoco
  course_clearance: 0.01
  course_physics: true   # the tube also around the exact baseline's body in the physics
  randomize: default
  action_mode: residual_full
  residual_base: tube
  command_tube: true
  residual_scale: 0.25
  observe_body: true
