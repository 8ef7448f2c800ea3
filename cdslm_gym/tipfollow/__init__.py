"""Layer 2, the tip-following algorithm of Sect. 3: feed-position record and replay, the
solvers (yardstick, yardstick-interp, exact, bisection, optimization), reference tables and
tracking metrics."""

from cdslm_gym.tipfollow.follower import *  # noqa: F403
from cdslm_gym.tipfollow.follower import __all__  # noqa: F401
