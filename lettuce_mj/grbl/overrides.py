"""Grbl v1.1's real-time overrides: feed (10-200 %), rapid (100, 50 or 25 %) and spindle
speed (10-200 %), set by the bytes 0x90-0x9D, reported as ``Ov:feed,rapid,spindle``.

An override scales the moves planned after it (the emulator plans each move once, where Grbl
re-plans the queued ones too)."""

from __future__ import annotations

from dataclasses import dataclass

LOWEST, HIGHEST = 10, 200
RAPID_STEPS = {0x95: 100, 0x96: 50, 0x97: 25}
FEED_STEPS = {0x91: 10, 0x92: -10, 0x93: 1, 0x94: -1}
SPINDLE_STEPS = {0x9A: 10, 0x9B: -10, 0x9C: 1, 0x9D: -1}
FEED_RESET, SPINDLE_RESET = 0x90, 0x99


@dataclass
class Overrides:
    feed: int = 100
    rapid: int = 100
    spindle: int = 100

    def apply(self, byte: int) -> bool:
        """Act on one override byte; whether a value changed."""
        before = (self.feed, self.rapid, self.spindle)
        if byte == FEED_RESET:
            self.feed = 100
        elif byte in FEED_STEPS:
            self.feed = min(max(self.feed + FEED_STEPS[byte], LOWEST), HIGHEST)
        elif byte in RAPID_STEPS:
            self.rapid = RAPID_STEPS[byte]
        elif byte == SPINDLE_RESET:
            self.spindle = 100
        elif byte in SPINDLE_STEPS:
            self.spindle = min(max(self.spindle + SPINDLE_STEPS[byte], LOWEST), HIGHEST)
        return (self.feed, self.rapid, self.spindle) != before

    def feed_mm_min(self, programmed_mm_min: float) -> float:
        return programmed_mm_min * self.feed / 100.0

    @property
    def rapid_share(self) -> float:
        """The share of the max rates a rapid moves at."""
        return self.rapid / 100.0

    def report(self) -> str:
        return f"{self.feed},{self.rapid},{self.spindle}"
