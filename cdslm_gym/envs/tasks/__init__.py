"""The tasks, one module each; importing this package imports them in the order of
``TASK_MODULES``, and each files its Gymnasium id (:func:`cdslm_gym.envs.task.register`).
A new task: its module here, and its name in ``TASK_MODULES``."""

from importlib import import_module

TASK_MODULES = ("tip_follow", "obstacle_course", "reach")

for _name in TASK_MODULES:
    import_module(f"{__name__}.{_name}")

__all__ = ["TASK_MODULES"]
