description: Confined scenes generated from the seed, kinematic backend with exact MuJoCo geom distances for clearance and collisions.
env_id: cdslm_gym/ObstacleCourse-v0
env_kwargs:
  backend: kinematic
  course_clearance: 0.01
  course_physics: true   # the tube also around the exact baseline's body in the physics
