"""The beam as a continuous-time state space (paper eq 12), with the core realized by GHM.

:func:`beam_model` is the public entry point: treatment, core temperature, stack and mesh in,
a :class:`~acld_plant.statespace.PlantModel` out (inputs speaker force in N and control
voltage in V, output tip displacement in m).

Calibration (done once, from the stack's ``rig`` facts, never retuned for the treatment):

* tip attachment mass: the clamped Euler-Bernoulli beam of Table 1 alone has its first mode at
  9.7 Hz; a lumped mass m at the free end lowers it. The frequency equation of a clamped beam
  with a tip mass, 1 + cos(l) cosh(l) + mu l (cos(l) sinh(l) - sin(l) cosh(l)) = 0 with
  l = beta L and mu = m / (rho A L), is solved for mu at the measured 7.02 Hz (closed form,
  :func:`calibrated_tip_mass`): 6.30 g for the paper's beam.
* structural damping of the aluminium: a modal damping matrix of the bare beam (aluminium
  plus tip mass) that gives every bare-beam mode the measured 1.73 % (equivalent to a loss
  factor 2 x 0.0173 at the bare-beam modes), applied to the w and theta DOFs of every
  treatment.

The treated beam then follows from the layer properties of the stack with no further tuning.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg
from scipy.optimize import brentq, minimize_scalar

from acld_core.contract import PLANT_INPUTS, PLANT_OUTPUTS, TREATMENTS
from acld_core.linsys import Mode, PlantModel, is_mode_pole
from acld_plant.errors import ModelError, StackError, ViscoelasticError
from acld_plant.fe import (
    BeamFE,
    assemble,
    build_section,
    modal_damping_matrix,
    quadratic_eigenvalues,
)
from acld_plant.stack import Stack, load_stack
from acld_plant.viscoelastic import (
    SERIES_KINDS,
    VALID_TEMPERATURE_C,
    CoreFit,
    complex_shear_modulus,
    fit_adf,
    fit_ghm,
)

MAX_ELEMENTS = 200
"""Largest mesh accepted by :func:`beam_model`."""


# --------------------------------------------------------------------------------------------
# Calibration
# --------------------------------------------------------------------------------------------


def calibrated_tip_mass(stack: Stack) -> float:
    """Tip attachment mass (kg) that puts the bare beam's first mode at the measured frequency.

    Closed-form inversion of the clamped-free Euler-Bernoulli frequency equation with a tip
    mass for the base beam of ``stack`` and ``stack.rig.bare_first_mode_hz``.

    Raises
    ------
    ModelError
        When the measured frequency is above the beam's own first mode (no mass can explain it).
    """
    base = stack.base
    rho_a = base.density_kg_m3 * stack.width_m * base.thickness_m
    ei = base.youngs_modulus_pa * stack.width_m * base.thickness_m**3 / 12.0
    lam = math.sqrt(2 * math.pi * stack.rig.bare_first_mode_hz * stack.length_m**2 * math.sqrt(rho_a / ei))
    if lam >= 1.8751040687:
        own = 1.8751040687**2 / (2 * math.pi * stack.length_m**2) * math.sqrt(ei / rho_a)
        raise ModelError(
            f"stack {stack.name!r}: bare_first_mode_hz {stack.rig.bare_first_mode_hz} Hz is at or above "
            f"the clamped beam's own first mode {own:.3f} Hz"
        )
    mu = (1 + math.cos(lam) * math.cosh(lam)) / (
        lam * (math.sin(lam) * math.cosh(lam) - math.cos(lam) * math.sinh(lam))
    )
    return mu * rho_a * stack.length_m


def clamped_beam_frequencies(stack: Stack, n_modes: int = 3) -> np.ndarray:
    """Analytic natural frequencies (Hz) of the bare clamped-free beam of ``stack`` without tip mass."""
    base = stack.base
    rho_a = base.density_kg_m3 * stack.width_m * base.thickness_m
    ei = base.youngs_modulus_pa * stack.width_m * base.thickness_m**3 / 12.0
    roots = [
        brentq(lambda x: 1 + math.cos(x) * math.cosh(x), (k - 1) * math.pi, k * math.pi)
        for k in range(1, n_modes + 1)
    ]
    return np.array([r**2 / (2 * math.pi * stack.length_m**2) * math.sqrt(ei / rho_a) for r in roots])


# --------------------------------------------------------------------------------------------
# Assembly of the structure (temperature independent, cached)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BeamStructure:
    """Temperature-independent part of a beam model.

    Attributes
    ----------
    stack : Stack
        The stack.
    fe : BeamFE
        Assembled, clamped FE model (mass includes the tip mass).
    damping : ndarray, shape (n, n)
        Structural damping of the aluminium, N s/m.
    speaker : ndarray, shape (n,)
        Load vector of 1 N of speaker force.
    tip_mass_kg : float
        Tip attachment mass used, kg.
    """

    stack: Stack
    fe: BeamFE
    damping: np.ndarray
    speaker: np.ndarray
    tip_mass_kg: float


def _stack_key(stack: str | Path | Stack) -> Any:
    """Cache key of a stack: the Stack itself, a built-in name, or a file path with its mtime."""
    if isinstance(stack, Stack):
        return stack
    path = Path(stack)
    if isinstance(stack, str) and not path.exists():
        return stack  # a built-in name (or an error load_stack will report)
    try:
        return (str(path.resolve()), path.stat().st_mtime_ns)
    except OSError:
        return str(stack)


@functools.lru_cache(maxsize=64)
def _structure_cached(
    stack_key: Any, treatment: str, n_elements: int, tip_mass_kg: float | None
) -> BeamStructure:
    stack = load_stack(stack_key[0] if isinstance(stack_key, tuple) else stack_key)
    return build_structure(stack, treatment, n_elements, tip_mass_kg)


def build_structure(
    stack: Stack, treatment: str, n_elements: int, tip_mass_kg: float | None = None
) -> BeamStructure:
    """Assemble the temperature-independent matrices of a beam (see :class:`BeamStructure`)."""
    tip = calibrated_tip_mass(stack) if tip_mass_kg is None else float(tip_mass_kg)
    section = build_section(stack, treatment)
    fe = assemble(section, stack.length_m, n_elements, tip)
    # Aluminium damping from the bare beam (aluminium + tip mass), on the w/theta DOFs.
    bare = assemble(build_section(stack, "bare"), stack.length_m, n_elements, tip)
    bare_damping = modal_damping_matrix(bare.mass, bare.stiffness, stack.rig.bare_damping_ratio)
    index = np.array([fe.dof_names.index(name) for name in bare.dof_names])
    damping = np.zeros_like(fe.mass)
    damping[np.ix_(index, index)] = bare_damping
    speaker = fe.point_force(stack.rig.speaker_position_m)
    return BeamStructure(stack, fe, damping, speaker, tip)


# --------------------------------------------------------------------------------------------
# The model
# --------------------------------------------------------------------------------------------


def beam_model(
    treatment: str = "acld",
    temperature_c: float = 20.0,
    stack: str | Path | Stack = "paper",
    n_elements: int = 5,
    tip_mass_kg: float | None = None,
    *,
    core_model: str = "adf",
    core_frequencies_hz: tuple[float, ...] | None = None,
) -> PlantModel:
    """Continuous-time state-space model of the beam at one core temperature.

    Parameters
    ----------
    treatment : str
        ``acld`` (voltage on the constraining layer), ``acpcld`` (passive PCLD plus bottom
        actuator), ``pcld`` (passive; the voltage input has no effect) or ``bare``.
    temperature_c : float
        Core temperature, C (10 to 60).
    stack : str, Path or Stack
        ``paper``, ``stiff`` or a stack file.
    n_elements : int
        Number of finite elements (1 to 200).
    tip_mass_kg : float or None
        Tip attachment mass, kg; None uses the calibrated mass (:func:`calibrated_tip_mass`).
    core_model : str
        Internal-variable realization of the core: ``adf`` (default; first-order anelastic
        displacement fields) or ``ghm`` (Golla-Hughes-McTavish mini-oscillators); see
        :mod:`acld_plant.viscoelastic` for why ADF is the default.
    core_frequencies_hz : tuple of float, optional
        Fixed term frequencies, Hz (K terms); default the module's set for ``core_model``.

    Returns
    -------
    PlantModel
        dt = 0; inputs ``("speaker_force", "control_voltage")`` in N and V; output
        ``("tip_displacement",)`` in m; D = 0.

    Notes
    -----
    State vector (n free DOFs, K series terms)::

        ADF:  x = [ q (n) | q' (n) | z_1 .. z_K (K n) ]                       (2 + K) n states
        GHM:  x = [ q (n) | q' (n) | z_1 .. z_K (K n) | z_1' .. z_K' (K n) ]  (2 + 2 K) n states
        bare: x = [ q (n) | q' (n) ]

    q are the physical nodal DOFs (m, rad) named in ``meta["dof_names"]``, q' their rates (m/s,
    rad/s). The z_k are the internal (dissipation) coordinates of term k, in the same nodal
    coordinates as q: z_k = H_k(s) q, a low-passed copy of the displacements, with
    H_k = w_k / (s + w_k) (ADF) or w_k^2 / (s^2 + 2 zeta_k w_k s + w_k^2) (GHM); the core
    force on the structure is -K_core G_0 [(1 + sum alpha_k) q - sum alpha_k z_k] = -G(s) K_core q,
    K_core being the core stiffness per unit shear modulus (``BeamFE.core_unit``).

    For one stack, treatment, n_elements, tip mass and core model, the dimension and the
    meaning of every state are the same at every temperature: only the alpha_k change (the term
    frequencies are fixed). A simulator can therefore keep the state vector unchanged when the
    temperature changes: the displacements and velocities do not jump (use
    ``meta["state_slices"]`` or :func:`physical_state_slice` to locate them) and the z_k remain
    the filtered core strains they were. The temperature-independent matrices are cached, so a
    rebuild at a new temperature costs about a GHM fit and a few small matrix products.

    Raises
    ------
    ModelError, StackError
        For an unknown treatment, bad temperature, mesh, tip mass or stack.
    """
    if treatment not in TREATMENTS:
        raise ModelError(f"treatment must be one of {TREATMENTS}, got {treatment!r}")
    try:
        temperature = float(temperature_c)
    except (TypeError, ValueError) as err:
        raise ModelError(f"temperature_c must be a number in C, got {temperature_c!r}") from err
    lo, hi = VALID_TEMPERATURE_C
    if not (math.isfinite(temperature) and lo <= temperature <= hi):
        raise ModelError(
            f"temperature_c must be within {lo} to {hi} C (the core data range), got {temperature_c!r}"
        )
    if (
        isinstance(n_elements, bool)
        or not isinstance(n_elements, (int, np.integer))
        or not (1 <= n_elements <= MAX_ELEMENTS)
    ):
        raise ModelError(f"n_elements must be an integer in 1..{MAX_ELEMENTS}, got {n_elements!r}")
    if tip_mass_kg is not None:
        try:
            tip_mass_kg = float(tip_mass_kg)
        except (TypeError, ValueError) as err:
            raise ModelError(f"tip_mass_kg must be a mass in kg or None, got {tip_mass_kg!r}") from err
        if not (math.isfinite(tip_mass_kg) and 0.0 <= tip_mass_kg <= 1.0):
            raise ModelError(f"tip_mass_kg must be within 0 to 1 kg, got {tip_mass_kg!r}")
    try:
        structure = _structure_cached(_stack_key(stack), treatment, int(n_elements), tip_mass_kg)
    except StackError:
        raise
    if core_model not in SERIES_KINDS:
        raise ModelError(f"core_model must be one of {SERIES_KINDS}, got {core_model!r}")
    ghm = None
    if structure.fe.section.core is not None:
        fitter = fit_adf if core_model == "adf" else fit_ghm
        options = {} if core_frequencies_hz is None else {"frequencies_hz": tuple(core_frequencies_hz)}
        try:
            ghm = fitter(temperature, structure.stack.core.material, **options)
        except ViscoelasticError as err:
            raise ModelError(f"{core_model.upper()} fit failed at {temperature} C: {err}") from err
    A, B, C, slices = realize(structure, ghm)
    D = np.zeros((1, 2))
    meta = _meta(structure, treatment, temperature, ghm, slices)
    return PlantModel(A=A, B=B, C=C, D=D, dt=0.0, inputs=PLANT_INPUTS, outputs=PLANT_OUTPUTS, meta=meta)


def realize(structure: BeamStructure, fit: CoreFit | None) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """State-space matrices A, B, C of a structure with its core realized by a GHM or ADF fit.

    Parameters
    ----------
    structure : BeamStructure
        Temperature-independent matrices.
    fit : CoreFit or None
        The core's series at the temperature wanted (None for a beam without core).

    Returns
    -------
    A : ndarray, shape (N, N)
    B : ndarray, shape (N, 2)
        Columns: speaker force (N), control voltage (V).
    C : ndarray, shape (1, N)
        Tip displacement, m.
    slices : dict
        State index ranges ``(start, stop)`` of ``displacement``, ``velocity``,
        ``core_coordinates`` and ``core_rates`` (empty range for ADF and bare).
    """
    fe = structure.fe
    n = fe.n_dofs
    r = n if fit is not None else 0
    k_terms = fit.n_terms if fit is not None else 0
    nz = k_terms * r
    second_order = fit is not None and fit.kind == "ghm"
    size = 2 * n + (2 * nz if second_order else nz)
    chol = scipy.linalg.cho_factor(fe.mass)
    stiffness = fe.stiffness.copy()
    A = np.zeros((size, size))
    A[:n, n : 2 * n] = np.eye(n)
    if fit is not None:
        g0 = fit.static_modulus_pa
        stiffness = stiffness + fit.high_frequency_modulus_pa * fe.core_unit
        minv_coupling = scipy.linalg.cho_solve(chol, fe.core_unit)  # M^-1 K_core
        eye = np.eye(r)
        for k in range(k_terms):
            omega = 2 * math.pi * fit.frequencies_hz[k]
            z = slice(2 * n + k * r, 2 * n + (k + 1) * r)
            A[n : 2 * n, z] = g0 * fit.alphas[k] * minv_coupling
            if second_order:
                zd = slice(2 * n + nz + k * r, 2 * n + nz + (k + 1) * r)
                A[z, zd] = eye
                A[zd, :n] = omega**2 * eye
                A[zd, z] = -(omega**2) * eye
                A[zd, zd] = -2 * fit.damping_ratios[k] * omega * eye
            else:
                A[z, :n] = omega * eye
                A[z, z] = -omega * eye
    A[n : 2 * n, :n] = -scipy.linalg.cho_solve(chol, stiffness)
    A[n : 2 * n, n : 2 * n] = -scipy.linalg.cho_solve(chol, structure.damping)
    B = np.zeros((size, 2))
    B[n : 2 * n, 0] = scipy.linalg.cho_solve(chol, structure.speaker)
    B[n : 2 * n, 1] = scipy.linalg.cho_solve(chol, fe.actuator)
    C = np.zeros((1, size))
    C[0, :n] = fe.tip_output()
    slices = {
        "displacement": (0, n),
        "velocity": (n, 2 * n),
        "core_coordinates": (2 * n, 2 * n + nz),
        "core_rates": (2 * n + nz, size),
    }
    return A, B, C, slices


def second_order_matrices(
    structure: BeamStructure, fit: CoreFit | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Symmetric finite-element matrices (M, C, K) of the beam augmented by its GHM coordinates.

    The classical GHM form (McTavish and Hughes 1993), built without the state-space algebra,
    for checking :func:`realize`: DOFs [q, z_1 .. z_K] with the coordinates of terms whose
    alpha_k is zero left out (they carry no force)::

        M_z,k = G_0 alpha_k / w_k^2 K_core,  C_z,k = 2 zeta_k G_0 alpha_k / w_k K_core,
        K = [[K_e + G_0 (1 + sum alpha) K_core, -G_0 alpha_k K_core], [..., G_0 alpha_k K_core]]

    Only for GHM fits (or no core); ADF has no second-order form.
    """
    fe = structure.fe
    if fit is None:
        return fe.mass, structure.damping, fe.stiffness
    if fit.kind != "ghm":
        raise ModelError(f"second_order_matrices needs a GHM fit, got kind {fit.kind!r}")
    core = fe.core_unit
    terms = [k for k in range(fit.n_terms) if fit.alphas[k] > 0]
    blocks_m = [fe.mass]
    blocks_c = [structure.damping]
    g0 = fit.static_modulus_pa
    coupling = []
    diagonal = []
    for k in terms:
        omega = 2 * math.pi * fit.frequencies_hz[k]
        a = g0 * fit.alphas[k]
        blocks_m.append(a / omega**2 * core)
        blocks_c.append(2 * fit.damping_ratios[k] * a / omega * core)
        coupling.append(-a * core)
        diagonal.append(a * core)
    M = scipy.linalg.block_diag(*blocks_m)
    C = scipy.linalg.block_diag(*blocks_c)
    K = scipy.linalg.block_diag(fe.stiffness + fit.high_frequency_modulus_pa * fe.core_unit, *diagonal)
    n = r = fe.n_dofs
    for i, block in enumerate(coupling):
        cols = slice(n + i * r, n + (i + 1) * r)
        K[:n, cols] = block
        K[cols, :n] = block.T
    return M, C, K


def _meta(
    structure: BeamStructure, treatment: str, temperature: float, ghm: CoreFit | None, slices: dict
) -> dict:
    stack = structure.stack
    fe = structure.fe
    meta: dict[str, Any] = {
        "source": "acld_plant.beam_model",
        "treatment": treatment,
        "temperature_c": temperature,
        "stack": stack.name,
        "stack_origin": stack.origin,
        "n_elements": fe.n_elements,
        "n_dofs": fe.n_dofs,
        "tip_mass_kg": structure.tip_mass_kg,
        "speaker_position_m": stack.rig.speaker_position_m,
        "sensor_position_m": stack.length_m,
        "length_m": stack.length_m,
        "actuator": None if fe.section.actuator is None else fe.section.actuator.name,
        "actuator_tip_force_n_per_v": float(np.abs(fe.actuator).max()) if fe.actuator.any() else 0.0,
        "bare_damping_ratio": stack.rig.bare_damping_ratio,
        "dof_names": list(fe.dof_names),
        "state_slices": {key: list(value) for key, value in slices.items()},
        "units": {"inputs": ["N", "V"], "outputs": ["m"]},
    }
    if ghm is not None:
        meta["core_model"] = {
            "kind": ghm.kind,
            "static_modulus_pa": ghm.static_modulus_pa,
            "alphas": list(ghm.alphas),
            "frequencies_hz": list(ghm.frequencies_hz),
            "damping_ratios": list(ghm.damping_ratios),
            "fit_band_hz": list(ghm.band_hz),
            "fit_max_relative_error": ghm.max_relative_error,
            "fit_max_loss_factor_error": ghm.max_loss_factor_error,
        }
    return meta


def physical_state_slice(model: PlantModel) -> tuple[slice, slice]:
    """Slices of the displacement and velocity states of a :func:`beam_model` model.

    Returns
    -------
    (slice, slice)
        ``x[displacement]`` are the nodal DOFs q (m, rad), ``x[velocity]`` their rates.
    """
    try:
        slices = model.meta["state_slices"]
        return slice(*slices["displacement"]), slice(*slices["velocity"])
    except (KeyError, TypeError) as err:
        raise ModelError("model has no meta['state_slices']; was it built by beam_model?") from err


# --------------------------------------------------------------------------------------------
# Derived quantities used by the CLI, the report and the tests
# --------------------------------------------------------------------------------------------


def shear_lag_length(stack: str | Path | Stack, temperature_c: float, frequency_hz: float) -> float:
    """Shear-lag length of the core under the constraining layer, m.

    l_s = 1 / sqrt(g) with g = |G*| / h2 (1 / (E1 h1) + 1 / (E3 h3)) per unit width: the
    distance over which the core transfers a change of axial force between the constraining
    layer and the beam. When l_s is much smaller than the bending wavelength the core acts as a
    rigid bond (little shear, little damping, little temperature sensitivity).
    """
    stack = load_stack(stack)
    if stack.core is None or stack.constraining is None:
        raise ModelError(f"stack {stack.name!r} has no core")
    modulus = abs(complex(complex_shear_modulus(frequency_hz, temperature_c, stack.core.material)))
    c = stack.constraining
    e3h3 = stack.base.youngs_modulus_pa * stack.base.thickness_m
    g = modulus / stack.core.thickness_m * (1.0 / (c.youngs_modulus_pa * c.thickness_m) + 1.0 / e3h3)
    return 1.0 / math.sqrt(g)


VIBRATION_DAMPING_LIMIT = 0.5
"""Poles more damped than this are internal-variable dynamics, not vibration modes."""


def vibration_modes(model: PlantModel, max_damping_ratio: float = VIBRATION_DAMPING_LIMIT) -> list[Mode]:
    """Modes of ``model`` with damping ratio below ``max_damping_ratio``, ascending in frequency.

    With the default ADF core, ``model.modes()`` already holds only structural modes; the GHM
    mini-oscillators, once coupled to the beam, add heavily damped complex pairs (damping
    ratio about 0.9) near their own frequencies, which this filter removes.
    """
    return [mode for mode in model.modes() if mode.damping_ratio < max_damping_ratio]


def first_mode_gain_db(model: PlantModel, input_name: str = "control_voltage") -> tuple[float, float]:
    """Peak magnitude (dB re 1 m per unit input) of the tip response near the first mode.

    Returns
    -------
    (gain_db, frequency_hz)
        Largest |G(i 2 pi f)| in a band of +-30 % around the first mode's frequency (-inf dB
        for an input with no effect, such as the voltage of ``pcld``).
    """
    modes = vibration_modes(model)
    if not modes:
        raise ModelError("model has no vibration mode")
    f1 = modes[0].frequency_hz
    column = model.inputs.index(input_name)
    if not model.B[:, column].any():
        return -math.inf, f1
    A, B, C = model.A, model.B[:, column], model.C[0]
    eye = np.eye(A.shape[0])

    def magnitude(f: float) -> float:
        return float(abs(C @ np.linalg.solve(2j * math.pi * f * eye - A, B)))

    # Coarse grid over +-30 %, then a bounded refinement of the peak (a few tens of solves).
    grid = np.linspace(0.7 * f1, 1.3 * f1, 25)
    values = [magnitude(f) for f in grid]
    k = int(np.argmax(values))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    result = minimize_scalar(
        lambda f: -magnitude(f), bounds=(lo, hi), method="bounded", options={"xatol": 1e-6 * f1}
    )
    peak_f, peak = (
        (float(result.x), -float(result.fun)) if -result.fun >= values[k] else (float(grid[k]), values[k])
    )
    return float(20 * math.log10(peak)), peak_f


PAPER_MEASURED = {
    "bare_first_mode_hz": 7.02,
    "bare_first_damping_ratio": 0.0173,
    "treated_first_mode_hz": 6.76,
    "treated_first_damping_ratio": 0.022,
    "treated_second_mode_hz": 47.0,
    "authority_difference_db": 20.0,
}
"""The paper's measured numbers (Table 1, the text on Table 2, the ERA results, Figure 9)."""


def paper_comparison(
    stack: str | Path | Stack = "paper", n_elements: int = 5, temperature_c: float = 20.0
) -> dict[str, Any]:
    """Model predictions next to the paper's measurements (no tuning beyond the bare beam).

    Returns
    -------
    dict
        ``rows``: list of ``{quantity, measured, predicted}``; plus ``tip_mass_kg``, ``stack``,
        ``n_elements``, ``temperature_c``. The treated beam is the ACLD beam in open loop
        (the AC/PCLD beam differs by its 28 um bottom film only).
    """
    bare = beam_model("bare", temperature_c, stack, n_elements)
    acld = beam_model("acld", temperature_c, stack, n_elements)
    acpcld = beam_model("acpcld", temperature_c, stack, n_elements)
    bare_modes, acld_modes = vibration_modes(bare), vibration_modes(acld)
    gain_acld, _ = first_mode_gain_db(acld)
    gain_acpcld, _ = first_mode_gain_db(acpcld)
    m = PAPER_MEASURED
    rows = [
        ("bare beam, mode 1 frequency (Hz)", m["bare_first_mode_hz"], bare_modes[0].frequency_hz),
        ("bare beam, mode 1 damping ratio", m["bare_first_damping_ratio"], bare_modes[0].damping_ratio),
        ("bare beam, mode 2 frequency (Hz)", None, bare_modes[1].frequency_hz),
        ("treated beam, mode 1 frequency (Hz)", m["treated_first_mode_hz"], acld_modes[0].frequency_hz),
        ("treated beam, mode 1 damping ratio", m["treated_first_damping_ratio"], acld_modes[0].damping_ratio),
        ("treated beam, mode 2 frequency (Hz)", m["treated_second_mode_hz"], acld_modes[1].frequency_hz),
        ("treated beam, mode 2 damping ratio", None, acld_modes[1].damping_ratio),
        (
            "ACLD minus AC/PCLD first-mode gain from voltage (dB)",
            m["authority_difference_db"],
            gain_acld - gain_acpcld,
        ),
    ]
    return {
        "stack": acld.meta["stack"],
        "n_elements": n_elements,
        "temperature_c": temperature_c,
        "tip_mass_kg": acld.meta["tip_mass_kg"],
        "acld_first_mode_gain_db": gain_acld,
        "acpcld_first_mode_gain_db": gain_acpcld,
        "rows": [{"quantity": q, "measured": meas, "predicted": pred} for q, meas, pred in rows],
    }


def temperature_sensitivity(
    stack: str | Path | Stack = "paper",
    temperatures_c: tuple[float, ...] = (10.0, 20.0, 30.0, 40.0, 50.0, 60.0),
    n_elements: int = 5,
    treatments: tuple[str, ...] = ("acld", "acpcld"),
) -> list[dict[str, Any]]:
    """First two modes, first-mode actuator gain and shear-lag length versus core temperature.

    Returns
    -------
    list of dict
        One per (treatment, temperature): ``treatment``, ``temperature_c``, ``f1_hz``,
        ``zeta1``, ``f2_hz``, ``zeta2``, ``voltage_gain_db`` (peak |tip/V| near mode 1, dB re
        1 m/V), ``speaker_gain_db`` (dB re 1 m/N), ``shear_lag_length_m`` (at f1), and
        ``core_modulus_pa``, ``core_loss_factor`` at f1.
    """
    rows = []
    loaded = load_stack(stack)
    for treatment in treatments:
        for temperature in temperatures_c:
            model = beam_model(treatment, temperature, loaded, n_elements)
            modes = vibration_modes(model)
            gain_v, _ = first_mode_gain_db(model, "control_voltage")
            gain_f, _ = first_mode_gain_db(model, "speaker_force")
            modulus = complex(complex_shear_modulus(modes[0].frequency_hz, temperature, loaded.core.material))
            rows.append(
                {
                    "treatment": treatment,
                    "temperature_c": temperature,
                    "f1_hz": modes[0].frequency_hz,
                    "zeta1": modes[0].damping_ratio,
                    "f2_hz": modes[1].frequency_hz,
                    "zeta2": modes[1].damping_ratio,
                    "voltage_gain_db": gain_v,
                    "speaker_gain_db": gain_f,
                    "shear_lag_length_m": shear_lag_length(loaded, temperature, modes[0].frequency_hz),
                    "core_modulus_pa": abs(modulus),
                    "core_loss_factor": modulus.imag / modulus.real,
                }
            )
    return rows


def complex_modulus_modes(
    treatment: str,
    temperature_c: float,
    stack: str | Path | Stack = "paper",
    n_elements: int = 5,
    n_modes: int = 2,
    tip_mass_kg: float | None = None,
    iterations: int = 30,
) -> list[Mode]:
    """Modes of the FE model with the core's exact complex modulus, by frequency iteration.

    An independent check of the internal-variable realization: for each mode, the quadratic
    eigenproblem (lambda^2 M + lambda C + K_e + G*(f, T) K_core) q = 0 is solved with the
    fractional-Zener modulus evaluated at the mode's own damped frequency f = Im(lambda)/(2 pi),
    and f is iterated to a fixed point.

    Returns
    -------
    list of Mode
        The lowest ``n_modes`` modes (frequency |lambda| / 2 pi in Hz, damping -Re lambda / |lambda|).
    """
    loaded = load_stack(stack)
    structure = _structure_cached(loaded, treatment, int(n_elements), tip_mass_kg)
    fe = structure.fe
    if fe.section.core is None:
        raise ModelError("complex_modulus_modes needs a treated beam (one with a core)")
    material = loaded.core.material
    undamped = np.sqrt(
        np.abs(scipy.linalg.eigh(fe.stiffness + 1e6 * fe.core_unit, fe.mass, eigvals_only=True))
    )
    modes = []
    for index in range(n_modes):
        omega = float(undamped[index])
        target = None
        for _ in range(iterations):
            modulus = complex(complex_shear_modulus(omega / (2 * math.pi), temperature_c, material))
            values = quadratic_eigenvalues(fe.mass, structure.damping, fe.stiffness + modulus * fe.core_unit)
            values = values[is_mode_pole(values)]
            ordered = values[np.argsort(np.abs(values))]
            target = ordered[index]
            if abs(target.imag - omega) < 1e-10 * omega:
                break
            omega = float(target.imag)
        modes.append(
            Mode(
                frequency_hz=float(abs(target) / (2 * math.pi)),
                damping_ratio=float(-target.real / abs(target)),
            )
        )
    return modes
