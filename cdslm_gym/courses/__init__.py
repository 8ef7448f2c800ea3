"""Layer 4, scenes around a path: random smooth paths and obstacle courses (pipe bend, plates
with holes, cylinder forest) designed around the reference's swept body and checked in
MuJoCo."""

from cdslm_gym.courses.design import *  # noqa: F403
from cdslm_gym.courses.design import __all__  # noqa: F401
