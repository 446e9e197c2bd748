"""Finite elements of the beam with ACLD / AC-PCLD treatment (paper eqs 1 to 10, Figure 2).

Axes: x along the beam from the clamp (m), z up through the thickness with z = 0 at the
mid-plane of the aluminium beam; the treatment (sensor, core, constraining layer) is on top,
the AC/PCLD bottom actuator underneath.

Degrees of freedom per node (treated beam): ``u1`` axial displacement of the constraining
layer's mid-plane, ``u3`` axial displacement of the base beam's mid-plane, ``w`` transverse
deflection, ``theta`` = w' the slope (all m, except theta in rad). The bare beam has ``w``
and ``theta`` only. Axial displacements are linear over an element, w is Hermite cubic
(eq 1). Node 0 is the clamp (all its DOFs fixed).

Kinematics (perfect bonding, no shear in the elastic layers, equal w through the thickness):

* base group (aluminium, PVDF sensor above it, bottom actuator below it; the paper's single
  equivalent layer 3): u(z) = u3 - z w';
* constraining layer 1 (thickness h1): u = u1 - (z - z1) w' about its mid-plane z1;
* core 2 (thickness h2) between z_b (top of the base group) and z_b + h2: u linear in z
  between the two faces, shear strain (the design contract's formula)::

      gamma = (u1 - u3 + d w') / h2,   d = h2 + h1 / 2 + z_b   (= h2 + (h1 + h3)/2 with no sensor)

Energies (eqs 4 and 5): each layer stores E A u_mid'^2 / 2 + E I_own w''^2 / 2 (I_own about
its own mid-plane; summed over the base group this is the parallel-axis composite) and the
core adds G A2 gamma^2 / 2; the core's own extension and bending use E2 = 2 (1 + nu) G, so
the whole core stiffness is G times one real matrix (``K_core_unit``), which is what the GHM
realization needs. Kinetic energy: rho A (u_mid^2 + w^2) / 2 per layer (Bernoulli-Euler: no
separate rotary inertia term).

Piezo actuation (Crawley and de Luis 1987): a voltage V on a layer of thickness h, Young's
modulus E and strain constant d31 induces the free strain Lambda = d31 V / h; the layer's
energy E A (u_mid' - Lambda)^2 / 2 gives the nodal load E b d31 V  integral(B_axial^T dx):
axial forces on u1 for the constraining layer (ACLD, eq 9) and axial forces plus moments
E b d31 V D2 on u3 and theta for the bottom actuator at distance D2 from the base mid-plane
(AC/PCLD, eq 10), in N/V and N m/V with no free gain. With an electrode over the full length
the interior nodal loads cancel and only the tip node is loaded.

This module is part of the numerical core: numpy and scipy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from acld_core.contract import TREATMENTS
from acld_plant.errors import ModelError
from acld_plant.stack import Stack

"""Treatments: ACLD (voltage on the constraining layer), AC/PCLD (passive PCLD plus a bottom
actuator driven by the voltage), PCLD (passive, no actuator), bare (the aluminium beam only)."""

TREATED_DOFS = ("u1", "u3", "w", "theta")
BARE_DOFS = ("w", "theta")

_GAUSS_POINTS, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(5)


@dataclass(frozen=True)
class SectionLayer:
    """One layer of the cross-section, with its kinematics.

    Attributes
    ----------
    name : str
        Role: ``aluminium``, ``sensor``, ``bottom_actuator``, ``core`` or ``constraining``.
    width_m, thickness_m : float
        b and h, m.
    density_kg_m3 : float
        rho, kg/m3.
    youngs_modulus_pa : float
        E, Pa (for the core: E per unit shear modulus, 2 (1 + nu), dimensionless).
    z_mid_m : float
        Height of the layer's mid-plane above the aluminium mid-plane, m.
    axial : (float, float, float)
        Coefficients (c_u1, c_u3, c_theta) with u_mid = c_u1 u1 + c_u3 u3 + c_theta w'.
    d31_m_per_v : float
        Piezo strain constant, m/V.
    """

    name: str
    width_m: float
    thickness_m: float
    density_kg_m3: float
    youngs_modulus_pa: float
    z_mid_m: float
    axial: tuple[float, float, float]
    d31_m_per_v: float = 0.0


@dataclass(frozen=True)
class Section:
    """Cross-section of a treated (or bare) beam.

    Attributes
    ----------
    treatment : str
        One of :data:`TREATMENTS`.
    dofs : tuple of str
        DOF kinds per node.
    elastic : tuple of SectionLayer
        Elastic layers (base group and constraining layer).
    core : SectionLayer or None
        The viscoelastic core (``youngs_modulus_pa`` = 2 (1 + nu) per unit G).
    shear_arm_m : float
        d of the core shear strain, m.
    actuator : SectionLayer or None
        The layer driven by the control voltage.
    """

    treatment: str
    dofs: tuple[str, ...]
    elastic: tuple[SectionLayer, ...]
    core: SectionLayer | None
    shear_arm_m: float
    actuator: SectionLayer | None


def build_section(stack: Stack, treatment: str) -> Section:
    """Arrange the stack's layers for a treatment (see the module docstring for the axes).

    Parameters
    ----------
    stack : Stack
        The layer stack.
    treatment : str
        One of :data:`TREATMENTS`.

    Returns
    -------
    Section
    """
    if treatment not in TREATMENTS:
        raise ModelError(f"treatment must be one of {TREATMENTS}, got {treatment!r}")
    b = stack.width_m
    base = stack.base
    h3 = base.thickness_m
    aluminium = SectionLayer(
        "aluminium", b, h3, base.density_kg_m3, base.youngs_modulus_pa, 0.0, (0.0, 1.0, 0.0)
    )
    if treatment == "bare":
        return Section("bare", BARE_DOFS, (aluminium,), None, 0.0, None)
    if stack.core is None or stack.constraining is None:
        raise ModelError(
            f"treatment {treatment!r} needs a core and constraining layer; stack {stack.name!r} has none"
        )
    layers = [aluminium]
    z_top = h3 / 2
    if stack.sensor is not None:
        s = stack.sensor
        z = z_top + s.thickness_m / 2
        layers.append(
            SectionLayer(
                "sensor",
                b,
                s.thickness_m,
                s.density_kg_m3,
                s.youngs_modulus_pa,
                z,
                (0.0, 1.0, -z),
                s.d31_m_per_v,
            )
        )
        z_top += s.thickness_m
    bottom = None
    if treatment == "acpcld":
        if stack.bottom_actuator is None:
            raise ModelError(f"treatment 'acpcld' needs a bottom_actuator; stack {stack.name!r} has none")
        a = stack.bottom_actuator
        z = -(h3 + a.thickness_m) / 2
        bottom = SectionLayer(
            "bottom_actuator",
            b,
            a.thickness_m,
            a.density_kg_m3,
            a.youngs_modulus_pa,
            z,
            (0.0, 1.0, -z),
            a.d31_m_per_v,
        )
        layers.append(bottom)
    core_doc = stack.core
    h2 = core_doc.thickness_m
    c = stack.constraining
    h1 = c.thickness_m
    z_core = z_top + h2 / 2
    z1 = z_top + h2 + h1 / 2
    core = SectionLayer(
        "core",
        b,
        h2,
        core_doc.density_kg_m3,
        2.0 * (1.0 + core_doc.poisson_ratio),
        z_core,
        (0.5, 0.5, 0.5 * (h1 / 2 - z_top)),
    )
    constraining = SectionLayer(
        "constraining", b, h1, c.density_kg_m3, c.youngs_modulus_pa, z1, (1.0, 0.0, 0.0), c.d31_m_per_v
    )
    layers.append(constraining)
    actuator = constraining if treatment == "acld" else bottom
    return Section(treatment, TREATED_DOFS, tuple(layers), core, h2 + h1 / 2 + z_top, actuator)


def _shape_rows(xi: float, length: float, dofs: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Interpolation row vectors (length 2 * len(dofs)) at xi in [0, 1] of an element."""
    nk = len(dofs)
    size = 2 * nk
    rows = {key: np.zeros(size) for key in ("u1", "u3", "du1", "du3", "w", "dw", "ddw")}
    lin = (1.0 - xi, xi)
    dlin = (-1.0 / length, 1.0 / length)
    hw = (
        1 - 3 * xi**2 + 2 * xi**3,
        length * (xi - 2 * xi**2 + xi**3),
        3 * xi**2 - 2 * xi**3,
        length * (xi**3 - xi**2),
    )
    hdw = (
        (-6 * xi + 6 * xi**2) / length,
        1 - 4 * xi + 3 * xi**2,
        (6 * xi - 6 * xi**2) / length,
        3 * xi**2 - 2 * xi,
    )
    hddw = (
        (-6 + 12 * xi) / length**2,
        (-4 + 6 * xi) / length,
        (6 - 12 * xi) / length**2,
        (6 * xi - 2) / length,
    )
    for node in (0, 1):
        base = node * nk
        for kind in ("u1", "u3"):
            if kind in dofs:
                rows[kind][base + dofs.index(kind)] = lin[node]
                rows["d" + kind][base + dofs.index(kind)] = dlin[node]
        iw = base + dofs.index("w")
        it = base + dofs.index("theta")
        rows["w"][iw], rows["w"][it] = hw[2 * node], hw[2 * node + 1]
        rows["dw"][iw], rows["dw"][it] = hdw[2 * node], hdw[2 * node + 1]
        rows["ddw"][iw], rows["ddw"][it] = hddw[2 * node], hddw[2 * node + 1]
    return rows


@dataclass(frozen=True)
class ElementMatrices:
    """Matrices of one element (size 2 * DOFs per node, node j then node k).

    Attributes
    ----------
    mass : ndarray
        Consistent mass, kg (and kg m, kg m^2 for slope DOFs).
    stiffness : ndarray
        Elastic layers' stiffness, N/m.
    core_shear : ndarray
        Core shear stiffness per unit shear modulus (m^3 ... per Pa).
    core_extension : ndarray
        Core extension and bending stiffness per unit Young's modulus of the core.
    actuator : ndarray
        Load per volt of the actuator layer, N/V (N m/V on slopes).
    """

    mass: np.ndarray
    stiffness: np.ndarray
    core_shear: np.ndarray
    core_extension: np.ndarray
    actuator: np.ndarray


def element_matrices(section: Section, length_m: float) -> ElementMatrices:
    """Integrate the element matrices of ``section`` over an element of length ``length_m`` (m)."""
    if not (math.isfinite(length_m) and length_m > 0):
        raise ModelError(f"element length must be > 0 m, got {length_m!r}")
    size = 2 * len(section.dofs)
    mass = np.zeros((size, size))
    stiff = np.zeros((size, size))
    shear = np.zeros((size, size))
    ext = np.zeros((size, size))
    act = np.zeros(size)
    layers = list(section.elastic) + ([section.core] if section.core is not None else [])
    for gp, gw in zip(_GAUSS_POINTS, _GAUSS_WEIGHTS, strict=True):
        xi = 0.5 * (gp + 1.0)
        weight = 0.5 * gw * length_m
        rows = _shape_rows(xi, length_m, section.dofs)
        for layer in layers:
            c1, c3, ct = layer.axial
            area = layer.width_m * layer.thickness_m
            u = c1 * rows["u1"] + c3 * rows["u3"] + ct * rows["dw"]
            du = c1 * rows["du1"] + c3 * rows["du3"] + ct * rows["ddw"]
            own_inertia = layer.width_m * layer.thickness_m**3 / 12.0
            mass += weight * layer.density_kg_m3 * area * (np.outer(u, u) + np.outer(rows["w"], rows["w"]))
            k_layer = (
                weight
                * layer.youngs_modulus_pa
                * (area * np.outer(du, du) + own_inertia * np.outer(rows["ddw"], rows["ddw"]))
            )
            if layer is section.core:
                ext += k_layer / layer.youngs_modulus_pa
            else:
                stiff += k_layer
            if layer is section.actuator:
                act += weight * layer.youngs_modulus_pa * layer.width_m * layer.d31_m_per_v * du
        if section.core is not None:
            core = section.core
            gamma = (rows["u1"] - rows["u3"] + section.shear_arm_m * rows["dw"]) / core.thickness_m
            shear += weight * core.width_m * core.thickness_m * np.outer(gamma, gamma)
    return ElementMatrices(mass, stiff, shear, ext, act)


@dataclass(frozen=True)
class BeamFE:
    """Assembled, clamped finite-element model of the beam (free DOFs only).

    Attributes
    ----------
    section : Section
        The cross-section.
    n_elements : int
        Number of elements.
    length_m : float
        Beam length, m.
    dof_names : tuple of str
        Name of each free DOF, e.g. ``w[5]`` for w at node 5 (node 0 is the clamp).
    mass : ndarray, shape (n, n)
        Mass matrix including the tip mass.
    stiffness : ndarray, shape (n, n)
        Stiffness of the elastic layers.
    core_shear, core_extension : ndarray, shape (n, n)
        Core stiffness per unit shear modulus and per unit core Young's modulus.
    actuator : ndarray, shape (n,)
        Load per volt of the control voltage, N/V (zeros when the treatment has no actuator).
    tip_mass_kg : float
        Lumped mass added at the free end (on w, and on u3 when present), kg.
    """

    section: Section
    n_elements: int
    length_m: float
    dof_names: tuple[str, ...]
    mass: np.ndarray
    stiffness: np.ndarray
    core_shear: np.ndarray
    core_extension: np.ndarray
    actuator: np.ndarray
    tip_mass_kg: float

    @property
    def n_dofs(self) -> int:
        """Number of free DOFs."""
        return len(self.dof_names)

    @property
    def core_unit(self) -> np.ndarray:
        """Whole core stiffness per unit shear modulus: shear + 2 (1 + nu) (extension + bending)."""
        if self.section.core is None:
            return np.zeros_like(self.stiffness)
        return self.core_shear + self.section.core.youngs_modulus_pa * self.core_extension

    def dof_index(self, kind: str, node: int) -> int:
        """Index of DOF ``kind`` (u1, u3, w, theta) at ``node`` (1..n_elements) in the free DOFs."""
        name = f"{kind}[{node}]"
        try:
            return self.dof_names.index(name)
        except ValueError as err:
            raise ModelError(f"no free DOF {name}; DOFs are {self.dof_names[:4]}...") from err

    def point_force(self, position_m: float) -> np.ndarray:
        """Consistent load vector of a unit transverse force (N) at ``position_m`` from the clamp."""
        if not (0.0 <= position_m <= self.length_m):
            raise ModelError(f"force position must be within 0..{self.length_m} m, got {position_m!r}")
        le = self.length_m / self.n_elements
        element = min(int(position_m / le), self.n_elements - 1)
        xi = position_m / le - element
        rows = _shape_rows(xi, le, self.section.dofs)
        full = np.zeros((self.n_elements + 1) * len(self.section.dofs))
        nk = len(self.section.dofs)
        full[element * nk : (element + 2) * nk] += rows["w"]
        return full[nk:]

    def tip_output(self) -> np.ndarray:
        """Row vector picking the tip deflection w at the free end, shape (n,)."""
        row = np.zeros(self.n_dofs)
        row[self.dof_index("w", self.n_elements)] = 1.0
        return row


def assemble(section: Section, length_m: float, n_elements: int, tip_mass_kg: float = 0.0) -> BeamFE:
    """Assemble ``n_elements`` equal elements of a cantilever and apply the clamp at x = 0.

    Parameters
    ----------
    section : Section
        Cross-section (from :func:`build_section`).
    length_m : float
        Beam length, m.
    n_elements : int
        Number of elements (>= 1).
    tip_mass_kg : float
        Lumped attachment mass at the free end, kg (>= 0).

    Returns
    -------
    BeamFE
    """
    if isinstance(n_elements, bool) or not isinstance(n_elements, (int, np.integer)) or n_elements < 1:
        raise ModelError(f"n_elements must be an integer >= 1, got {n_elements!r}")
    if not (math.isfinite(tip_mass_kg) and tip_mass_kg >= 0):
        raise ModelError(f"tip_mass_kg must be >= 0 kg, got {tip_mass_kg!r}")
    n_elements = int(n_elements)
    element = element_matrices(section, length_m / n_elements)
    nk = len(section.dofs)
    total = (n_elements + 1) * nk
    parts = {}
    for name in ("mass", "stiffness", "core_shear", "core_extension"):
        matrix = np.zeros((total, total))
        block = getattr(element, name)
        for e in range(n_elements):
            sl = slice(e * nk, (e + 2) * nk)
            matrix[sl, sl] += block
        parts[name] = matrix[nk:, nk:]
    actuator = np.zeros(total)
    for e in range(n_elements):
        actuator[e * nk : (e + 2) * nk] += element.actuator
    names = tuple(f"{kind}[{node}]" for node in range(1, n_elements + 1) for kind in section.dofs)
    mass = parts["mass"]
    tip = n_elements - 1
    mass[tip * nk + section.dofs.index("w"), tip * nk + section.dofs.index("w")] += tip_mass_kg
    if "u3" in section.dofs:
        mass[tip * nk + section.dofs.index("u3"), tip * nk + section.dofs.index("u3")] += tip_mass_kg
    return BeamFE(
        section,
        n_elements,
        float(length_m),
        names,
        mass,
        parts["stiffness"],
        parts["core_shear"],
        parts["core_extension"],
        actuator[nk:],
        float(tip_mass_kg),
    )


def modal_damping_matrix(mass: np.ndarray, stiffness: np.ndarray, damping_ratio: float) -> np.ndarray:
    """Viscous damping matrix giving every mode of (M, K) the same damping ratio.

    C = M Phi diag(2 zeta omega_i) Phi^T M with mass-normalized modes Phi (Phi^T M Phi = I);
    at each mode this equals a structural (hysteretic) loss factor eta = 2 zeta.

    Parameters
    ----------
    mass, stiffness : ndarray, shape (n, n)
        Symmetric, M positive definite, K positive definite.
    damping_ratio : float
        zeta >= 0.

    Returns
    -------
    ndarray, shape (n, n)
        Symmetric positive semi-definite damping matrix, N s/m.
    """
    omega2, modes = scipy.linalg.eigh(stiffness, mass)
    if np.any(omega2 <= 0):
        raise ModelError("modal damping needs a positive definite stiffness (is the beam clamped?)")
    weights = 2.0 * damping_ratio * np.sqrt(omega2)
    left = mass @ modes
    return (left * weights) @ left.T


def quadratic_eigenvalues(mass: np.ndarray, damping: np.ndarray, stiffness: np.ndarray) -> np.ndarray:
    """Eigenvalues lambda of (lambda^2 M + lambda C + K) x = 0 (rad/s), finite ones only.

    Solved on the symmetric linearization [[C, M], [M, 0]] z lambda = [[-K, 0], [0, M]] z,
    without inverting M (independent of the state-space construction).
    """
    n = mass.shape[0]
    zero = np.zeros((n, n))
    a = np.block([[-stiffness, zero], [zero, mass]])
    b = np.block([[damping, mass], [mass, zero]])
    values = scipy.linalg.eig(a, b, right=False)
    return values[np.isfinite(values)]
