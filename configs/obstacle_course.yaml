description: Confined scenes (pipe bend, plates with holes, cylinder forest) generated from the seed.
env_id: cdslm_gym/ObstacleCourse-v0
env_kwargs:
  backend: mujoco
  course_clearance: 0.01
  course_physics: true   # the tube also around the exact baseline's body in the physics
