"""Leaders: virtual leaders with analytic motion (and, later, aircraft flying a path)."""

from testbed.leaders.virtual import (
    Circle,
    LeaderSample,
    RoundedRectangle,
    StraightLine,
    VirtualLeader,
)

__all__ = ["Circle", "LeaderSample", "RoundedRectangle", "StraightLine", "VirtualLeader"]
