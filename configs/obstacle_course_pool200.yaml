description: "A fixed set of 200 confined scenes (courses 0-199, each generated once and kept with its model; Procgen's num_levels), kinematic backend: the fast way to train. Evaluate on new courses with --env-kwargs num_courses:None."
env_id: cdslm_gym/ObstacleCourse-v0
env_kwargs:
  backend: kinematic
  course_clearance: 0.01
  course_physics: true   # the tube also around the exact baseline's body in the physics
  num_courses: 200
  start_course: 0
