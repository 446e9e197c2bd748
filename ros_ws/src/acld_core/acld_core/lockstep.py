"""The lockstep start: every reader of the session's signals has sample 1.

In lockstep the beam publishes sample 1 as soon as it starts stepping, and a reliable DDS
writer delivers a sample only to the readers it has matched when it writes it (volatile
durability: a reader matched later never gets it). A writer is matched to a reader when the
writer's process has handled the reader's discovery announcement, and one process's
announcements of its readers are handled, by every other process, in the order the readers
were created (they travel on one reliable discovery stream each). The start therefore hangs on
one topic, the laser topic ``/acld/tip_displacement``, which every node that records or takes
the session's signals subscribes to:

1. A node that takes the laser samples (a taker: the recorder, the identifier, the controller)
   creates its laser subscription after its subscriptions to the other signals of the session
   (:func:`laser_last`; the recorder's later subscriptions, to ``/parameter_events``,
   ``/diagnostics`` and topics found while it runs, are not the session's signals). Whoever
   sees its laser subscription has seen, and matched, those other readers. Takers read
   reliably; the live view, which reads best effort and only while someone watches, is none.
2. A node that publishes a signal of the session in lockstep waits until it sees
   ``lockstep_wait_subscribers`` reliable laser subscriptions besides its own before it
   starts: the speaker and the voltage excitation create their publisher then (their
   ``/clock`` reader exists from their start), so that their writer is matched to every
   reader at its creation; the controller, whose writer exists from the start, creates its
   laser subscription then.
3. The beam holds its first step until its laser writer has matched
   ``lockstep_wait_subscribers`` takers (the controller's last subscription included) and its
   inputs have their publishers. Its own writers (laser, applied voltage, ``/clock``) are then
   matched to every reader of rule 1, and the controller's and the speaker's to theirs by
   rule 2.

What the rules do not order: the beam's own two readers, matched by writers that existed
before the beam started, get 0.3 s to be matched after the rest holds; an input that is later
than that shows as a timed-out step, counted in the beam's ``missed_samples``, not as a gap.
The graph (``ros2 run acld_bringup graph``) sets the counts from the takers it starts
(``acld_bringup.graph_plan.TIP_SUBSCRIBERS``). A node started by hand with the counts at 0 starts
at once, as before; a taker that never appears holds the session (the waiting node says so in
its log).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Final, TypeVar

from acld_core.contract import TIP_TOPIC
from acld_core.parameters import INTEGER, ParameterSpec

#: Name of the start-wait parameter of every node of the lockstep start (rules 2 and 3).
WAIT_SUBSCRIBERS: Final = "lockstep_wait_subscribers"
#: Largest count a node accepts.
MAX_WAIT_SUBSCRIBERS: Final = 64

_T = TypeVar("_T")


def laser_last(items: Iterable[_T], topic_of: Callable[[_T], str] = str) -> list[_T]:
    """``items`` in their order with the laser topic's last (rule 1 of the lockstep start).

    Parameters
    ----------
    items : iterable
        Subscriptions to create, in the order wanted otherwise.
    topic_of : callable
        The topic name of an item (default: the item itself is the name).

    Returns
    -------
    list
        The items whose topic is not the laser topic, in their order, then those whose topic
        is, in theirs.
    """
    items = list(items)
    return [i for i in items if topic_of(i) != TIP_TOPIC] + [i for i in items if topic_of(i) == TIP_TOPIC]


def publisher_wait_spec(starts: str) -> ParameterSpec:
    """The start-wait parameter of a node that publishes a session signal (rule 2).

    Parameters
    ----------
    starts : str
        What the node does once the count is reached (for the description).

    Returns
    -------
    ParameterSpec
        The integer parameter ``lockstep_wait_subscribers``, default 0, range 0 to
        :data:`MAX_WAIT_SUBSCRIBERS`, read-only.
    """
    return ParameterSpec(
        WAIT_SUBSCRIBERS,
        0,
        INTEGER,
        f"lockstep: reliable subscriptions of {TIP_TOPIC} besides this node's own to see before it "
        f"{starts} ({{range}}; 0: at once; the graph counts the takers it starts)",
        0,
        MAX_WAIT_SUBSCRIBERS,
    )


def start_wait_line(count: int, starts: str) -> str:
    """The log line of a node that waits (rule 2): ``count`` laser subscriptions, then ``starts``
    (the same words as in its :func:`publisher_wait_spec`).

    Parameters
    ----------
    count : int
        Reliable laser subscriptions, besides the node's own, it waits for.
    starts : str
        What the node does once they are seen.

    Returns
    -------
    str
        The line, naming the laser topic.
    """
    return f"lockstep: waiting for {count} subscriptions of {TIP_TOPIC} besides its own before it {starts}"
