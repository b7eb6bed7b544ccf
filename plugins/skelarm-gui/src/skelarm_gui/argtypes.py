"""Argparse ``type`` helpers shared by the GUI commands (player, teach recorder), so one
command does not import another's window module for them."""

from __future__ import annotations

import argparse

__all__ = ["parse_number"]


def parse_number(text: str, *, allow_zero: bool = False) -> float:
    """An argparse ``type``: a finite number > 0 (>= 0 with ``allow_zero``)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (value >= 0 if allow_zero else value > 0) or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be {'>=' if allow_zero else '>'} 0, got {text}")
    return value
