"""Localising while the pull is still going, one sample at a time (a robot's node).

- :mod:`~pedloc.stream.localizer`: :class:`StreamingLocalizer`, the states it goes through;
- :mod:`~pedloc.stream.events`: what it says on a push (:class:`StreamEvent`);
- :mod:`~pedloc.stream.parse`: its settings and a push's numbers, checked at the front door;
- :mod:`~pedloc.stream.align`: wrench and pose on their own stamps, paired as they come;
- :mod:`~pedloc.stream.pull`: the buffered samples and the pull's rows in {W};
- :mod:`~pedloc.stream.detect`: the still hand and the pull's start (``waiting``, ``still``);
- :mod:`~pedloc.stream.pulling`: the pull (``pulling``): the window's end, the running
  estimates, the final fit;
- :mod:`~pedloc.stream.fit`: how a window is fitted, from the pull's rows in place;
- :mod:`~pedloc.stream.stop`: when a running estimate may stop the pull, and its radius.
"""

from .events import EventKind, State, StreamEvent
from .localizer import StreamingLocalizer, push_pick
from .stop import STOP_CONSECUTIVE, StopRule

__all__ = ["STOP_CONSECUTIVE", "EventKind", "State", "StopRule", "StreamEvent",
           "StreamingLocalizer", "push_pick"]
