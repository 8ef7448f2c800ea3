"""Deprecated: moved to :mod:`cdslm_gym.envs.vector`."""

from cdslm_gym._moved import alias

alias(__name__, "cdslm_gym.envs.vector")
