"""Simulation time <-> `builtin_interfaces/Time` stamps (integer ns, as the stepper counts time)."""

from __future__ import annotations

from typing import Protocol

from builtin_interfaces.msg import Time as TimeMsg


class StampLike(Protocol):
    """A `builtin_interfaces/Time` or its `cdr_wire` decoding."""

    @property
    def sec(self) -> int: ...

    @property
    def nanosec(self) -> int: ...


def stamp_ns(stamp: StampLike) -> int:
    """The stamp as an integer number of ns."""
    return ns_of(int(stamp.sec), int(stamp.nanosec))


def ns_of(sec: int, nanosec: int) -> int:
    """A stamp's two fields (a decoded message's sec [s] and nanosec [ns]) as ns."""
    return sec * 1_000_000_000 + nanosec


def stamp_seconds(stamp: StampLike) -> float:
    """The stamp in s (ns / 1e9, as both backends compute times)."""
    return stamp_ns(stamp) / 1e9


def split_ns(t_ns: int) -> tuple[int, int]:
    """(sec, nanosec) of a time in ns."""
    sec, nanosec = divmod(int(t_ns), 1_000_000_000)
    return sec, nanosec


def seconds_ns(t: float) -> int:
    """A time in s as ns (rounded)."""
    return round(t * 1e9)


def stamp_of_ns(t_ns: int) -> TimeMsg:
    sec, nanosec = split_ns(t_ns)
    return TimeMsg(sec=sec, nanosec=nanosec)


def set_stamp_ns(stamp: TimeMsg, t_ns: int) -> None:
    """Write `t_ns` [ns] into `stamp` in place."""
    stamp.sec, stamp.nanosec = split_ns(t_ns)


def set_stamp(stamp: TimeMsg, t: float) -> None:
    """Write sim time `t` [s] into `stamp` in place."""
    set_stamp_ns(stamp, seconds_ns(t))
