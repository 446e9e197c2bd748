"""Option values of the experiment's commands (``experiment`` and ``experiment --study
temperature``) beyond the plain comma-separated list (:func:`acld_core.parameters.comma_list`),
parsed one way for both."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence

from acld_core.parameters import comma_list


def comma_temperatures(text: str) -> tuple[float, ...]:
    """The temperatures of a ``--temperatures`` value, C.

    Parameters
    ----------
    text : str
        Comma-separated numbers, C (``"20, 45"``).

    Returns
    -------
    tuple of float
        The temperatures in order, C; empty for a blank value (the caller judges whether a
        blank list and non-finite values are allowed).

    Raises
    ------
    ValueError
        An item that is not a number; the message is the command's error text.
    """
    try:
        return tuple(float(item) for item in comma_list(text))
    except ValueError:
        raise ValueError(f"--temperatures must be numbers in C, got {text!r}") from None


def comma_subset(choices: Sequence[str]) -> Callable[[str], str]:
    """argparse type: a comma-separated list of some of ``choices``, each named once at most."""

    def parse(text: str) -> str:
        given = comma_list(text)
        unknown = [name for name in given if name not in choices]
        if unknown or not given:
            raise argparse.ArgumentTypeError(
                f"{', '.join(map(repr, unknown)) or 'nothing'} given; choose from {', '.join(choices)}"
            )
        return text

    return parse
