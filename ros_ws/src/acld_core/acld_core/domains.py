"""ROS domain ids claimed for a while by one process of this host.

Every graph the testbed starts by itself (a test session, each session of an experiment, on
whichever machine runs it) takes a domain of its own so that two graphs never share one: a
claim is an exclusive lock on a per-domain file in the temporary directory, released when the
claim ends or its process exits. Domains 1..101 and 215..232 keep the DDS ports clear of
Linux's ephemeral port range.
"""

from __future__ import annotations

import fcntl
import os
import random
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Final

#: Domain ids whose DDS ports stay clear of Linux's ephemeral port range.
SAFE_DOMAINS: Final = (*range(1, 102), *range(215, 233))


class DomainClaim:
    """An exclusive claim on one ROS domain id; :meth:`release` (or process exit) ends it."""

    def __init__(self, domain: int, handle: IO[str]) -> None:
        self.domain = domain
        self._handle: IO[str] | None = handle

    def release(self) -> None:
        """End the claim (idempotent)."""
        if self._handle is not None:
            self._handle.close()
            self._handle = None


def claim_domain(candidates: Sequence[int] = SAFE_DOMAINS) -> DomainClaim:
    """Claim a domain id, chosen at random among ``candidates``, that no other claim holds.

    Parameters
    ----------
    candidates : sequence of int
        ROS domain ids to choose from (default :data:`SAFE_DOMAINS`).

    Returns
    -------
    DomainClaim
        The claim on the chosen domain; it holds until :meth:`DomainClaim.release` or the
        end of this process.

    Raises
    ------
    RuntimeError
        Every candidate is held by another claim on this host.
    """
    order = list(candidates)
    random.SystemRandom().shuffle(order)
    for domain in order:
        path = Path(tempfile.gettempdir()) / f"acld-ros-domain-{domain}.lock"
        handle = path.open("a")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        return DomainClaim(domain, handle)
    raise RuntimeError(f"every ROS domain of {len(order)} candidates is held by another graph on this host")


@contextmanager
def claimed_domain(candidates: Sequence[int] = SAFE_DOMAINS) -> Iterator[int]:
    """``with claimed_domain() as domain:`` a domain id held for the block.

    Parameters
    ----------
    candidates : sequence of int
        ROS domain ids to choose from (default :data:`SAFE_DOMAINS`).

    Yields
    ------
    int
        The claimed domain id, released when the block ends.

    Raises
    ------
    RuntimeError
        Every candidate is held by another claim on this host (see :func:`claim_domain`).
    """
    claim = claim_domain(candidates)
    try:
        yield claim.domain
    finally:
        claim.release()


def domains_from_environment(variable: str = "ACLD_TEST_ROS_DOMAIN_ID") -> Sequence[int]:
    """The candidates: the one domain ``variable`` names when it is set, else :data:`SAFE_DOMAINS`.

    Parameters
    ----------
    variable : str
        Name of the environment variable that may hold one domain id.

    Returns
    -------
    sequence of int
        ``(id,)`` when ``variable`` is set and not blank, else :data:`SAFE_DOMAINS`.

    Raises
    ------
    ValueError
        ``variable`` is set to something that is not an integer.
    """
    value = os.environ.get(variable, "").strip()
    return (int(value),) if value else SAFE_DOMAINS
