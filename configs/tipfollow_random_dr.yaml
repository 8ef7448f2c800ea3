description: A random smooth path per reset, physics in water with domain randomization (the default preset - current up to 0.3 m/s, tip payload up to 0.2 kg, density +-3 %, cable stiffness +-20 %, joint damping +-50 %, joint friction up to 0.05 N m, pretension +-50 %).
env_id: cdslm_gym/TipFollow-v0
env_kwargs:
  backend: mujoco
  random_path: true
  randomize: default   # or the ranges: {current: 0.3, payload: 0.2, density: 0.03, ...} (RandomizationConfig)
