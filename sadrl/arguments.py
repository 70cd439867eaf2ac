"""Argument types of the ``sadrl`` command: each refuses a bad value with one line naming it."""

from __future__ import annotations

import argparse

from sadrl.errors import UsageError

__all__ = ["Parser", "int_at_least", "POSITIVE", "COUNT", "share", "device"]


class Parser(argparse.ArgumentParser):
    """Reports a command line that does not parse as one line (a :class:`UsageError`), not usage and exit."""

    def error(self, message: str):
        raise UsageError(f"{message} (see {self.prog} --help)")


def int_at_least(least: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < least:
            raise argparse.ArgumentTypeError(f"must be at least {least}, got {value}")
        return value

    return parse


POSITIVE, COUNT = int_at_least(1), int_at_least(0)


def share(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"must lie in [0, 1], got {value:g}")
    return value


def device(text: str) -> str:
    from sadrl.devices import available_device

    try:
        available_device(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    return text
