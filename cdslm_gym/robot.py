"""Deprecated: moved to :mod:`cdslm_gym.core.robot`."""

from cdslm_gym._moved import alias

alias(__name__, "cdslm_gym.core.robot")
