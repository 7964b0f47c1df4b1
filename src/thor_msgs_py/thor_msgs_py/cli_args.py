"""argparse value checks shared by the project's command lines (a bad value: one line, exit 2)."""
from __future__ import annotations

import argparse


def positive(text: str) -> float:
    """A float > 0."""
    v = float(text)
    if not v > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return v


def non_negative(text: str) -> float:
    """A float >= 0."""
    v = float(text)
    if not v >= 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return v


def rt_priority(text: str) -> int:
    """A real-time priority: an integer 0..99 (0: none)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer 0..99, got {text}") from None
    if not 0 <= v <= 99:
        raise argparse.ArgumentTypeError(f"must be 0..99, got {text}")
    return v
