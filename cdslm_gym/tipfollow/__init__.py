"""Layer 2, the tip-following algorithm of Sect. 3: feed-position record and replay, the
solvers (yardstick, yardstick-interp, exact, bisection, optimization), reference tables and
tracking metrics.

* :mod:`~cdslm_gym.tipfollow.follower` - :class:`TipFollower` and its target finders;
* :mod:`~cdslm_gym.tipfollow.results` - :func:`follow_path`, :func:`follow_feeds`, metrics;
* :mod:`~cdslm_gym.tipfollow.record` - :class:`FeedRecord`;
* :mod:`~cdslm_gym.tipfollow.reference` - :class:`ReferenceTable`.
"""

from cdslm_gym.tipfollow.follower import (
    FEED_QUANTUM,
    METHODS,
    PathTooShortError,
    TerminalRecord,
    TipFollower,
    feed_key,
)
from cdslm_gym.tipfollow.record import FeedRecord
from cdslm_gym.tipfollow.reference import ReferenceTable
from cdslm_gym.tipfollow.results import (
    TipFollowResult,
    body_deviation,
    extended_path_distance,
    follow_feeds,
    follow_path,
)

__all__ = [
    "METHODS",
    "TerminalRecord",
    "TipFollower",
    "TipFollowResult",
    "follow_path",
    "extended_path_distance",
    "body_deviation",
    "PathTooShortError",
    "FeedRecord",
    "ReferenceTable",
    "follow_feeds",
    "FEED_QUANTUM",
    "feed_key",
]
