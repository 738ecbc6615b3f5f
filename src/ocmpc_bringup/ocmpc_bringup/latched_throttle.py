"""What the live view relays again of a latched topic while a client stays subscribed (no rclpy:
the policy is tested on its own)."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class LatchedThrottle:
    """Which messages of one latched topic to relay while clients stay subscribed (a client that
    subscribes later is sent the newest at once). A message equal to the last relayed one but for
    its header stamp (CDR bytes 4-12 of a message whose first field is a std_msgs/Header) is not
    relayed again; a changed one at most every `period_s`, the newest of those held back then sent
    by `due`."""

    period_s: float
    stamped: bool  # the message type starts with a std_msgs/Header
    relayed: bytes | None = None
    relayed_at: float = -float("inf")
    held: bytes | None = field(default=None, repr=False)

    def _same(self, raw: bytes) -> bool:
        if self.relayed is None or len(raw) != len(self.relayed):
            return False
        if not self.stamped:
            return raw == self.relayed
        return raw[:4] == self.relayed[:4] and raw[12:] == self.relayed[12:]

    def offer(self, raw: bytes, now: float) -> bytes | None:
        """The message to relay now, or None (repeated, or held back until `due`)."""
        if self._same(raw):
            self.held = None
            return None
        if now - self.relayed_at >= self.period_s:
            self.held = None
            self.relayed, self.relayed_at = raw, now
            return raw
        self.held = raw
        return None

    def due(self, now: float) -> bytes | None:
        """The held-back message once its period is over."""
        if self.held is None or now - self.relayed_at < self.period_s:
            return None
        raw, self.held = self.held, None
        self.relayed, self.relayed_at = raw, now
        return raw
