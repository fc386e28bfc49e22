"""Work that waits for a sample counter: a setpoint or a disturbance sent ahead of its sample.

The driver's and the card's sample counters are 32-bit and wrap, so "reached" is modular: a counter
has reached a target when it is the target or at most half the counter's range after it.  ROS-free.
"""

from __future__ import annotations

from typing import Generic, TypeVar

COUNTER_RANGE = 1 << 32
Item = TypeVar("Item")


def reached(counter: int, target: int) -> bool:
    """Whether sample `counter` is `target` or comes after it (modulo 2**32).

    Parameters
    ----------
    counter, target : int
        Sample counters (any integers; taken modulo 2**32).

    Returns
    -------
    bool
    """
    return (counter - target) % COUNTER_RANGE < COUNTER_RANGE // 2


class SampleSchedule(Generic[Item]):
    """Items waiting for their sample; `due(counter)` hands out those whose sample has come, in order."""

    def __init__(self) -> None:
        self._waiting: list[tuple[int, int, Item]] = []
        self._added = 0

    def __len__(self) -> int:
        return len(self._waiting)

    def add(self, target: int, item: Item) -> None:
        """Keep `item` until sample `target` (items for the same sample keep their order of arrival).

        Parameters
        ----------
        target : int
            The sample counter it waits for.
        item
            Anything.
        """
        self._waiting.append((target % COUNTER_RANGE, self._added, item))
        self._added += 1

    def offer(self, target: int, item: Item, handled: int | None) -> bool:
        """Keep `item` for sample `target` unless that sample has been handled already.

        Parameters
        ----------
        target : int
            The sample counter it is for.
        item
            Anything.
        handled : int or None
            The last sample handled (None: none yet).

        Returns
        -------
        bool
            True if kept; False if `target` is `handled` or earlier: late, the caller applies it at once.
        """
        if handled is not None and reached(handled, target):
            return False
        self.add(target, item)
        return True

    def due(self, counter: int) -> list[Item]:
        """Remove and return every item whose sample `counter` has reached, by target, then by arrival.

        Parameters
        ----------
        counter : int
            The current sample counter.

        Returns
        -------
        list
            The items due (empty if none).
        """
        ready = [w for w in self._waiting if reached(counter, w[0])]
        if not ready:
            return []
        self._waiting = [w for w in self._waiting if not reached(counter, w[0])]
        ready.sort(key=lambda w: (-((counter - w[0]) % COUNTER_RANGE), w[1]))   # the longest waiting first
        return [w[2] for w in ready]
