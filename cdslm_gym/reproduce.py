"""Deprecated: moved to :mod:`cdslm_gym.tools.reproduce`."""

from cdslm_gym._moved import alias

alias(__name__, "cdslm_gym.tools.reproduce")
