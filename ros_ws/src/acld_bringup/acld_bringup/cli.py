"""Option values of the experiment's commands (``experiment`` and ``experiment --study
temperature``): comma-separated lists, parsed one way for both."""

from __future__ import annotations


def comma_list(text: str) -> tuple[str, ...]:
    """The items of a comma-separated option value, each stripped, blank items dropped.

    Parameters
    ----------
    text : str
        The option's value, e.g. ``"acld, acpcld"``.

    Returns
    -------
    tuple of str
        The items in order (``("acld", "acpcld")``); empty for a blank value.
    """
    return tuple(item.strip() for item in text.split(",") if item.strip())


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
