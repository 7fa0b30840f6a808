"""The rule for a spec's source time: what an arrival's `time` may do (documented in
services/monitor/README.md, "Source time and flight epochs").

- `time` missing: the arrival takes the spec's current time (as before).
- `time` not finite (NaN, ±inf): an input error, counted; the sample is skipped (an inf
  time used to freeze spec time forever).
- a small step back (< BACK_S, topics interleave): clamped to the current time.
- a key that is behind the spec's time but whose own clock did not go back (each key's last
  time is kept) is *lagging*, not restarting: another monitor's outputs under load, events a
  service stamps with the vehicle time it saw. Clamped, like a small step back; only a key
  whose own time went back by more than BACK_S can be a reboot.
- a jump back (a key's own clock) by more than BACK_S, or ahead by more than AHEAD_S: the
  sample is *held*, not used. If the next CONFIRM arrivals continue the new clock (each within
  AHEAD_S after the previous one and not back on the old clock), the change is real:
    back  -> a new flight epoch (the vehicle rebooted): the spec is reset explicitly (fresh
             state, seq continues), a `flightEpoch` event and a verdict say so, and the held
             samples are replayed into the fresh state;
    ahead -> the clock resumed after a gap (link outage): the held samples are replayed,
             state carries over.
  If instead a held key comes back on the old clock (or GLITCH_AFTER arrivals of other keys
  stay on it), the held samples were a glitch (one `time_boot_ms` hiccup that shifted source
  time by 46 days): they are counted as input errors and dropped. Meanwhile arrivals of other
  keys on the old clock are used as usual.

Pure: no Zenoh here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

BACK_S = 2.0
AHEAD_S = 600.0
CONFIRM = 3
GLITCH_AFTER = 2 * CONFIRM


@dataclass
class Judgement:
    action: str  # "use", "clamp", "missing", "bad", "hold", "epoch", "resume", "glitch"
    time: float | None = None
    held: list[tuple[str, Any, float]] = field(default_factory=list)  # samples to replay / drop


class SourceClock:
    """Per-spec judge of arrival times against the spec's current time."""

    def __init__(self, back_s: float = BACK_S, ahead_s: float = AHEAD_S, confirm: int = CONFIRM) -> None:
        self.back_s = back_s
        self.ahead_s = ahead_s
        self.confirm = confirm
        self._held: list[tuple[str, Any, float]] = []
        self._direction = ""
        self._last_by_key: dict[str, float] = {}
        self._old_clock_seen = 0  # arrivals of other keys on the old clock while holding

    @property
    def holding(self) -> int:
        return len(self._held)

    def judge(self, key: str, payload: Any, raw: Any, current: float | None) -> Judgement:
        if raw is None:
            return Judgement("missing", current)
        if isinstance(raw, bool) or not isinstance(raw, int | float) or not math.isfinite(raw):
            return Judgement("bad")
        t = float(raw)
        own = self._last_by_key.get(key)
        self._last_by_key[key] = t
        if current is None:
            return Judgement("use", t)
        if self._held:
            last_held = self._held[-1][2]
            if current - self.back_s <= t <= current + self.ahead_s:  # on the old clock
                held_keys = {k for k, _, _ in self._held}
                self._old_clock_seen += 1
                if key in held_keys or self._old_clock_seen >= GLITCH_AFTER:
                    held, self._held = self._held, []
                    return Judgement("glitch", t, held)
                return Judgement("clamp" if t < current else "use", max(t, current))
            if last_held - self.back_s <= t <= last_held + self.ahead_s:  # the new clock goes on
                self._held.append((key, payload, t))
                if len(self._held) > self.confirm:
                    held, self._held = self._held, []
                    return Judgement("epoch" if self._direction == "back" else "resume", held[0][2], held)
                return Judgement("hold", t)
            # neither clock: this sample is the new candidate
        if t < current - self.back_s and (own is None or t >= own - self.back_s):
            return Judgement("clamp", current)  # lagging behind the other keys, its own clock goes on
        if t < current - self.back_s or t > current + self.ahead_s:
            self._held = [(key, payload, t)]
            self._old_clock_seen = 0
            self._direction = "back" if t < current else "ahead"
            return Judgement("hold", t)
        if t < current:
            return Judgement("clamp", current)
        return Judgement("use", t)


def non_finite(value: Any, depth: int = 0) -> bool:
    """True when a value (or one inside a small struct/list) is NaN or ±inf. None (no
    update) and the runtime's NULL (a present null, binding.py) are finite: a null input
    is a value of every type, not an input error."""
    if isinstance(value, float):
        return not _isfinite(value)
    if depth >= 3:
        return False
    if isinstance(value, dict):
        values: Any = value.values()
    elif isinstance(value, list | tuple):
        values = value[:64]
    else:
        return False
    # hot path (every arrival of a whole-record input): a loop, not a generator per level
    for v in values:
        if isinstance(v, float):
            if not _isfinite(v):
                return True
        elif isinstance(v, dict | list | tuple) and non_finite(v, depth + 1):
            return True
    return False


_isfinite = math.isfinite
