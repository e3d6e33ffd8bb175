"""The customer's yield: standing still with nobody speaking is itself a customer action.

The shopkeeper model answers customer actions. A customer who walks up to a camera and looks
at it in silence does nothing the paper's discretisation sees after the walk, so a robot
trained on it can only offer help while the customer is still walking over, or never. Liu et
al. ("Learning proactive behavior for interactive social robots", Autonomous Robots 42,
2018) add a **yield** action: the customer stays where they are and says nothing for a
while, which a proactive shopkeeper answers (approaches, offers help) and a passive one does
not. The predictor learns which from the data, like every other answer.

:class:`YieldTimer` is the pure clock of that action (no I/O; time is sample stamps): a
customer's quiet spell starts when their stop is confirmed (at the moment they slowed down)
and starts over whenever the shop side (or another customer) is heard; once it has lasted
``yield_s``, :meth:`YieldTimer.due` names the customer once, and the next yield needs a new
spell. Who acts has the floor: after the customer spoke the spell waits until the shop side
is heard, and a customer standing there when the shop side sets off walking (coming over to
offer help) waits until the shop side is heard (a recognised utterance arrives only when it
is over, so a shopkeeper answering or walking over to speak is not a customer yielding). A
customer who stops while the shop side walks (following them to the next product) starts a
spell: arrived and silent, that is the cue for an introduction.
:class:`~netrobot.learning.online.OnlineRows` runs it, so training rows and the behaviour
service's rows get their yields from one code path.
"""

from __future__ import annotations

YIELD_S = 1.0
"""Default quiet spell before a yield, seconds. A stop is confirmed ``min_stop_s`` (1 s)
after the customer slowed down (:class:`~netrobot.learning.segmentation.Segmenter`), so 1 s
is the earliest a yield can be known; a shopkeeper who approaches a browsing customer does so
one to a few seconds after they stop."""


class YieldTimer:
    """Quiet spells of still customers (module docstring); ``yield_s`` None: never due."""

    def __init__(self, yield_s: float | None = YIELD_S) -> None:
        if yield_s is not None and not yield_s > 0:
            raise ValueError(f"yield_s must be positive seconds, not {yield_s!r}")
        self.yield_s = yield_s
        self._still: dict[int, int | None] = {}
        """Customer track -> since when it has been quiet (ns); None: yielded this spell."""
        self._heard_ns = 0

    def still(self, track_id: int, since_ns: int) -> None:
        """A customer's stop was confirmed; they stand still since ``since_ns`` (the spell
        starts then, or when anyone was last heard if that was later)."""
        self._still[track_id] = max(since_ns, self._heard_ns)

    def moved(self, track_id: int) -> None:
        """A customer walks (or left): no yield while they do."""
        self._still.pop(track_id, None)

    forget = moved

    def heard(self, stamp_ns: int, *, speaker: int | None = None) -> None:
        """Someone was heard at ``stamp_ns``: every still customer's quiet spell starts
        over, except the speaker's own (a customer who spoke waits for the answer)."""
        self._heard_ns = max(self._heard_ns, stamp_ns)
        for tid, since in self._still.items():
            if tid == speaker:
                self._still[tid] = None
            else:
                self._still[tid] = stamp_ns if since is None else max(since, stamp_ns)

    def shop_walks(self) -> None:
        """The shop side set off walking: the customers standing now wait until it is
        heard."""
        for tid in self._still:
            self._still[tid] = None

    def due(self, now_ns: int) -> list[int]:
        """The customers whose quiet spell has lasted ``yield_s`` at ``now_ns``, each once."""
        if self.yield_s is None:
            return []
        limit = int(self.yield_s * 1e9)
        out = [tid for tid, since in self._still.items()
               if since is not None and now_ns - since >= limit]
        for tid in out:
            self._still[tid] = None
        return out


__all__ = ["YIELD_S", "YieldTimer"]
