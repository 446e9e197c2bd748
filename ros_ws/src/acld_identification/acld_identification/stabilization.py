"""Model order and spurious modes from a stabilization diagram.

A stabilization diagram lists the modes identified at increasing model orders (from one
factorization: :func:`acld_identification.era.stabilization`, or the subspace one). Physical
modes stay put as the order grows; noise and computational modes wander. Here a pole at order
n_k *continues* a pole at the previous order n_(k-1) when

============  ================================================================  ==========
criterion     meaning                                                           default
============  ================================================================  ==========
frequency     |f_k - f_(k-1)| / f_(k-1)                                          < 1 %
damping       |zeta_k - zeta_(k-1)| / zeta_(k-1)                                 < 10 %
shape         MAC of the residues C_i B_i (every input/output pair)             > 0.95
============  ================================================================  ==========

Only admissible poles enter (0 < zeta < 0.5, below 0.9 of the Nyquist frequency). A *stable
mode* is a chain of continued poles over at least ``min_orders`` (6) orders of the diagram
whose median MPC is at least ``era.MPC_MIN`` (a normal mode's residues share one phase line;
the noise modes a high order picks up, stable as they may be, do not). The model order
chosen is the lowest order of the diagram at which every stable mode has a *converged* pole:
within :data:`CONVERGED_FREQUENCY_TOL` in frequency and :data:`CONVERGED_DAMPING_TOL` in damping
of its chain's median over all orders (the diagram's consensus), and which is at least the
number of states those modes need. The first order at which a mode appears is often not yet
converged: with too few states the realization spends them on the mode and the unmodelled
dynamics near it together (the stiff stack's 82 Hz mode at order 4: damping 12 % over its
value at orders 6 to 24). Where no order has every mode converged, the lowest order at which
every stable mode has a pole. Among the converged orders the identification keeps the one whose
refined model fits the held-out data best (:mod:`acld_identification.identify`); the spread of
a mode over the converged orders is the model-order part of its uncertainty
(:func:`order_spread`). In the realization
at that order, the modes that belong to a stable chain are kept whatever their EMAC and MPC
(a mode stable across orders is never removed as spurious); the other modes are flagged
"not stable across orders" and removed by modal truncation.

References
----------
B. Peeters, G. De Roeck, "Stochastic system identification for operational modal analysis: a
review", J. Dynamic Systems, Measurement, and Control 123(4), 2001.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from acld_identification.era import MPC_MIN
from acld_identification.errors import IdentificationError

FREQUENCY_TOL = 0.01
DAMPING_TOL = 0.10
MAC_MIN = 0.95
MIN_ORDERS = 6
#: A stable mode's pole at an order is converged when within these of its chain's median.
CONVERGED_FREQUENCY_TOL = 0.002
CONVERGED_DAMPING_TOL = 0.05
NOT_STABLE = "not stable across orders"


def mac(a, b) -> float:
    """Modal assurance criterion |a^H b|^2 / (|a|^2 |b|^2) of two complex vectors (0..1)."""
    a = np.asarray(a, dtype=complex).ravel()
    b = np.asarray(b, dtype=complex).ravel()
    if a.size != b.size:
        raise IdentificationError(f"MAC of vectors of {a.size} and {b.size} entries")
    den = float(np.vdot(a, a).real * np.vdot(b, b).real)
    return float(abs(np.vdot(a, b)) ** 2 / den) if den > 0 else 0.0


def admissible(mode, dt: float) -> bool:
    """A pole that can be a structural mode: 0 < zeta < 0.5, below 0.9 of the Nyquist frequency."""
    return 0 < mode.damping_ratio < 0.5 and mode.frequency_hz < 0.9 * 0.5 / dt


@dataclass(frozen=True)
class StableMode:
    """A chain of continued poles across model orders.

    Attributes
    ----------
    frequency_hz, damping_ratio : float
        Median over the chain (Hz, dimensionless).
    orders : tuple of int
        Orders of the diagram at which the chain has a pole.
    members : tuple
        The chain's modes, one per order (same objects as in the diagram).
    """

    frequency_hz: float
    damping_ratio: float
    orders: tuple[int, ...]
    members: tuple


def _continues(new, old, frequency_tol, damping_tol, mac_min) -> bool:
    if abs(new.frequency_hz - old.frequency_hz) > frequency_tol * old.frequency_hz:
        return False
    if abs(new.damping_ratio - old.damping_ratio) > damping_tol * old.damping_ratio:
        return False
    if new.shape and old.shape and len(new.shape) == len(old.shape):
        return mac(new.shape, old.shape) > mac_min
    return True


def stable_modes(
    diagram,
    dt: float,
    frequency_tol: float = FREQUENCY_TOL,
    damping_tol: float = DAMPING_TOL,
    mac_min: float = MAC_MIN,
    min_orders: int = MIN_ORDERS,
) -> list[StableMode]:
    """Chains of poles continued across consecutive orders of ``diagram``.

    Parameters
    ----------
    diagram : list of (int, list of EraMode)
        Orders ascending, with the modes identified at each.
    dt : float
        Sample period (s).
    frequency_tol, damping_tol : float
        Relative tolerances between consecutive orders.
    mac_min : float
        Least MAC of the shapes between consecutive orders.
    min_orders : int
        Least number of consecutive orders of a stable mode.

    Returns
    -------
    list of StableMode, ascending in frequency.
    """
    if not diagram:
        raise IdentificationError("the stabilization diagram is empty (no order could be realized)")
    diagram = sorted(diagram, key=lambda entry: entry[0])
    open_chains: list[list[tuple[int, object]]] = []
    closed: list[list[tuple[int, object]]] = []
    for order, modes in diagram:
        candidates = [mode for mode in modes if admissible(mode, dt)]
        taken: set[int] = set()
        continued = []
        # Each chain takes the closest compatible pole of this order (by frequency), at most one.
        for chain in sorted(open_chains, key=lambda c: -len(c)):
            last = chain[-1][1]
            best, best_distance = None, np.inf
            for index, mode in enumerate(candidates):
                if index in taken or not _continues(mode, last, frequency_tol, damping_tol, mac_min):
                    continue
                distance = abs(mode.frequency_hz - last.frequency_hz) / last.frequency_hz
                if distance < best_distance:
                    best, best_distance = index, distance
            if best is None:
                closed.append(chain)
                continue
            taken.add(best)
            chain.append((order, candidates[best]))
            continued.append(chain)
        for index, mode in enumerate(candidates):
            if index not in taken:
                continued.append([(order, mode)])
        open_chains = continued
    closed.extend(open_chains)
    closed = _merge(sorted(closed, key=lambda c: c[0][0]), frequency_tol, damping_tol)
    out = []
    for chain in closed:
        if len(chain) < min_orders:
            continue
        members = tuple(mode for _, mode in chain)
        if np.median([m.mpc for m in members]) < MPC_MIN:
            continue
        out.append(
            StableMode(
                frequency_hz=float(np.median([m.frequency_hz for m in members])),
                damping_ratio=float(np.median([m.damping_ratio for m in members])),
                orders=tuple(order for order, _ in chain),
                members=members,
            )
        )
    out.sort(key=lambda chain: chain.frequency_hz)
    return out


def _merge(chains, frequency_tol, damping_tol):
    """Join chains of one mode interrupted at some order (no order in common, medians agree)."""
    merged: list[list] = []
    summary: list[tuple[float, float, set]] = []
    for chain in chains:
        f = float(np.median([mode.frequency_hz for _, mode in chain]))
        z = float(np.median([mode.damping_ratio for _, mode in chain]))
        orders = {order for order, _ in chain}
        for index, (f2, z2, orders2) in enumerate(summary):
            if abs(f - f2) <= frequency_tol * f2 and abs(z - z2) <= damping_tol * z2 and not orders & orders2:
                merged[index].extend(chain)
                merged[index].sort(key=lambda entry: entry[0])
                orders2 |= orders
                break
        else:
            merged.append(list(chain))
            summary.append((f, z, set(orders)))
    return merged


def _converged(chain: StableMode, order: int) -> bool:
    """Whether ``chain``'s pole at ``order`` is within the convergence tolerances of its median."""
    for chain_order, member in zip(chain.orders, chain.members, strict=True):
        if chain_order == order:
            return (
                abs(member.frequency_hz - chain.frequency_hz)
                <= (CONVERGED_FREQUENCY_TOL * chain.frequency_hz)
                and abs(member.damping_ratio - chain.damping_ratio)
                <= CONVERGED_DAMPING_TOL * chain.damping_ratio
            )
    return False


def select_order(diagram, chains: list[StableMode]) -> int:
    """Lowest order of ``diagram`` at which every stable mode has a converged pole (at least 2
    states per mode; see the module's description).

    Falls back to the lowest order at which every stable mode has a pole, converged or not, and
    then to the order at which the most stable modes have a pole (chains that end before others
    begin).
    """
    orders = sorted(order for order, _ in diagram)
    if not chains:
        return orders[0]
    need = 2 * len(chains)
    converged = converged_orders(diagram, chains)
    if converged:
        return converged[0]
    best, best_count = orders[-1], -1
    for order in orders:
        count = sum(order in chain.orders for chain in chains)
        if count == len(chains) and order >= need:
            return order
        if count > best_count:
            best, best_count = order, count
    return best


def converged_orders(diagram, chains: list[StableMode]) -> list[int]:
    """Orders of ``diagram`` (ascending) at which every stable mode has a converged pole and
    which hold at least 2 states per mode: the candidates of the model order."""
    if not chains:
        return []
    need = 2 * len(chains)
    orders = sorted(order for order, _ in diagram)
    return [o for o in orders if o >= need and all(_converged(chain, o) for chain in chains)]


def order_spread(chains: list[StableMode], frequency_hz: float, orders) -> np.ndarray | None:
    """The model-order spread of the stable mode nearest ``frequency_hz`` (Hz): the range of its
    chain's poles at ``orders`` (the orders the model's order was chosen among),
    ``[[f_low, f_high], [zeta_low, zeta_high]]`` (Hz, dimensionless), shape (2, 2); None when
    no chain's median is within :data:`FREQUENCY_TOL` of ``frequency_hz`` or it has no pole
    at those orders.

    The output-error covariance of a mode assumes the model's order is right; the other orders
    the diagram agrees on are as consistent with the data, so an honest interval holds their
    poles too.
    """
    near = [c for c in chains if abs(c.frequency_hz - frequency_hz) <= FREQUENCY_TOL * c.frequency_hz]
    if not near:
        return None
    chain = min(near, key=lambda c: abs(c.frequency_hz - frequency_hz))
    wanted = set(orders)
    members = [m for o, m in zip(chain.orders, chain.members, strict=True) if o in wanted]
    if not members:
        return None
    f = [m.frequency_hz for m in members]
    z = [m.damping_ratio for m in members]
    return np.array([[min(f), max(f)], [min(z), max(z)]], dtype=float)


def classify(modes, chains: list[StableMode], order: int):
    """The modes of the realization at ``order`` with stable ones cleared and others flagged.

    Returns (modes, stable_orders) where ``stable_orders[i]`` is the tuple of orders of the
    chain that mode i belongs to (empty when it belongs to none).
    """
    at_order = {}
    for chain in chains:
        for chain_order, member in zip(chain.orders, chain.members, strict=True):
            if chain_order == order:
                at_order[complex(member.eigenvalue)] = chain.orders
    out, stable_orders = [], []
    for mode in modes:
        orders = next(
            (value for key, value in at_order.items() if abs(key - complex(mode.eigenvalue)) < 1e-9),
            (),
        )
        if orders:
            out.append(replace(mode, flags=()))
        else:
            flags = mode.flags if NOT_STABLE in mode.flags else (*mode.flags, NOT_STABLE)
            out.append(replace(mode, flags=flags))
        stable_orders.append(tuple(int(o) for o in orders))
    return out, stable_orders
