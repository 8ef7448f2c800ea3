"""Deprecated: moved to :mod:`cdslm_gym.core.kinematics`."""

from cdslm_gym._moved import alias

alias(__name__, "cdslm_gym.core.kinematics")
