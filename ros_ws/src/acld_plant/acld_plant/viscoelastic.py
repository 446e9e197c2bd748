"""Temperature- and frequency-dependent shear modulus of the viscoelastic core, and its GHM/ADF fits.

The core material (DYAD-606 by default) is described by a fractional-derivative Zener model
on a master curve, shifted in temperature by an Arrhenius law::

    G*(f, T) = (G_r + G_g (i 2 pi f a_T tau)^alpha) / (1 + (i 2 pi f a_T tau)^alpha)
    a_T      = exp(E_a / R (1/T - 1/T_ref))            (T in kelvin)

with G_r the rubbery and G_g the glassy shear modulus (Pa). The loss factor is
eta = Im G* / Re G*.

The DYAD-606 parameters are derived from the facts gathered in the design contract (Ver and
Beranek, *Noise and Vibration Control Engineering*, 2nd ed., 2006, Table 14.1, and the paper's
Table 2), see :data:`DYAD_606` and :func:`derive_fractional_zener`:

* peak loss factor 1.0, at 21 C for 10 Hz, 38 C for 100 Hz and 54 C for 1000 Hz: the
  Arrhenius activation energy is the least-squares slope through those three points
  (111.4 kJ/mol; the peak moves 16.5 C per decade near 38 C);
* rubbery plateau Young's modulus 0.83 MPa, hence G_r = 0.83 MPa / 3 (incompressible core);
* |G*| = 20 MPa at 20 C and 10 Hz (paper, Table 2), which fixes G_g; the modulus at the
  loss peak is then 18.5 MPa, near the 41 MPa / 3 = 13.7 MPa of the maker's transition region;
* the fractional order alpha follows from the peak loss factor and G_g / G_r.

A frequency-dependent modulus has no plain state-space form; it is realized in the time domain
by internal variables, fitted at one temperature over 1 to 200 Hz:

* :func:`fit_ghm`: a Golla-Hughes-McTavish series (Golla and Hughes 1985; McTavish and Hughes
  1993; used for ACLD by Lam, Saunders and Inman 1995, cited by the paper)::

      G(s) = G_0 (1 + sum_k alpha_k (s^2 + 2 zeta_k w_k s) / (s^2 + 2 zeta_k w_k s + w_k^2))

* :func:`fit_adf`: an anelastic-displacement-field series (Lesieutre and Bianchini 1995), the
  first-order relaxations s / (s + w_k) in place of the mini-oscillators.

In both, the term frequencies w_k (and GHM damping ratios zeta_k) are FIXED, log-spaced a
decade beyond the fit band on each side and independent of temperature; G_0 is the relaxed
modulus of the material and only the alpha_k are fitted, by non-negative least squares on the
relative complex error. Fixed terms mean the beam model has the same internal variables, with
the same meaning, at every temperature; alpha_k >= 0 makes the realization passive (stable).

The beam model uses ADF by default: for this broad, fractional-order loss peak, 8 first-order
terms fit to 0.5 % where 7 critically damped GHM oscillators reach 1.2 %, with half the
internal states per term, and the GHM oscillators (double real poles) split into heavily
damped complex pairs once coupled to the beam, which pollute modal listings. GHM remains
available (``beam_model(..., core_model="ghm")``) and is tested the same way.

This module is part of the numerical core: numpy and scipy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq, nnls

from acld_core.contract import BEAM_TEMPERATURE_RANGE_C
from acld_plant.errors import ViscoelasticError

GAS_CONSTANT = 8.314462618
"""Molar gas constant R in J/(mol K)."""

KELVIN_OFFSET = 273.15

VALID_TEMPERATURE_C = BEAM_TEMPERATURE_RANGE_C
"""Temperature range (C) over which the DYAD-606 fit is supported by data: the range of
``temperature_c`` the beam accepts, defined in the contract for the tools that check it."""

VALID_FREQUENCY_HZ = (1.0, 200.0)
"""Frequency band (Hz) the GHM/ADF series are fitted over by default."""


@dataclass(frozen=True)
class FractionalZener:
    """A fractional-derivative Zener (four-parameter) material with Arrhenius shift.

    Attributes
    ----------
    name : str
        Material name.
    rubbery_shear_modulus_pa : float
        Low-frequency (relaxed) shear modulus G_r, Pa.
    glassy_shear_modulus_pa : float
        High-frequency (unrelaxed) shear modulus G_g, Pa.
    fractional_order : float
        alpha, 0 < alpha < 1.
    relaxation_time_s : float
        tau at the reference temperature, s.
    reference_temperature_c : float
        T_ref, degrees Celsius.
    activation_energy_j_mol : float
        E_a of the Arrhenius shift, J/mol.
    source : str
        Where the numbers come from.
    """

    name: str
    rubbery_shear_modulus_pa: float
    glassy_shear_modulus_pa: float
    fractional_order: float
    relaxation_time_s: float
    reference_temperature_c: float
    activation_energy_j_mol: float
    source: str = ""

    def __post_init__(self) -> None:
        checks = (
            ("rubbery_shear_modulus_pa", self.rubbery_shear_modulus_pa > 0, "> 0"),
            (
                "glassy_shear_modulus_pa",
                self.glassy_shear_modulus_pa > self.rubbery_shear_modulus_pa,
                "> rubbery_shear_modulus_pa",
            ),
            ("fractional_order", 0.0 < self.fractional_order < 1.0, "in (0, 1)"),
            ("relaxation_time_s", self.relaxation_time_s > 0, "> 0"),
            ("activation_energy_j_mol", self.activation_energy_j_mol >= 0, ">= 0"),
            ("reference_temperature_c", self.reference_temperature_c > -KELVIN_OFFSET, "> -273.15"),
        )
        for name, ok, expected in checks:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and ok):
                raise ViscoelasticError(f"{self.name}: {name} must be finite and {expected}, got {value!r}")


def shift_factor(temperature_c: float | np.ndarray, material: FractionalZener) -> np.ndarray:
    """Arrhenius shift factor a_T (dimensionless; > 1 below the reference temperature).

    Parameters
    ----------
    temperature_c : float or ndarray
        Temperature, degrees Celsius.
    material : FractionalZener
        The material.
    """
    temperature_k = np.asarray(temperature_c, dtype=float) + KELVIN_OFFSET
    reference_k = material.reference_temperature_c + KELVIN_OFFSET
    return np.exp(material.activation_energy_j_mol / GAS_CONSTANT * (1.0 / temperature_k - 1.0 / reference_k))


def derive_fractional_zener(
    *,
    name: str,
    rubbery_shear_modulus_pa: float,
    peak_loss_factor: float,
    peak_points: tuple[tuple[float, float], ...],
    modulus_point: tuple[float, float, float],
    source: str = "",
) -> FractionalZener:
    """Derive fractional-Zener parameters from loss-peak and modulus facts.

    Parameters
    ----------
    name : str
        Material name.
    rubbery_shear_modulus_pa : float
        Relaxed shear modulus, Pa.
    peak_loss_factor : float
        Maximum loss factor (dimensionless).
    peak_points : tuple of (temperature_c, frequency_hz)
        Where the loss factor peaks; at least two points. The first one is the reference
        temperature. The activation energy is the least-squares Arrhenius slope through them.
    modulus_point : (temperature_c, frequency_hz, modulus_pa)
        One value of |G*|, which fixes the glassy modulus.
    source : str
        Provenance text stored on the result.

    Returns
    -------
    FractionalZener
    """
    if len(peak_points) < 2:
        raise ViscoelasticError(f"peak_points needs at least two (C, Hz) points, got {peak_points!r}")
    temps = np.array([p[0] for p in peak_points], dtype=float) + KELVIN_OFFSET
    freqs = np.array([p[1] for p in peak_points], dtype=float)
    slope, _ = np.polyfit(1.0 / temps, np.log(freqs), 1)
    activation = -slope * GAS_CONSTANT
    t_ref_c, f_ref = peak_points[0]
    g_r = rubbery_shear_modulus_pa

    def eta_max(ratio: float, order: float) -> float:
        # Peak of the fractional Zener loss factor, reached at (omega tau)^alpha = ratio^-1/2.
        theta = order * math.pi / 2
        return (ratio - 1) * math.sin(theta) / (2 * math.sqrt(ratio) + (ratio + 1) * math.cos(theta))

    def material_for(glassy: float) -> FractionalZener:
        ratio = glassy / g_r
        order = brentq(lambda a: eta_max(ratio, a) - peak_loss_factor, 1e-3, 0.999)
        tau = ratio ** (-0.5 / order) / (2 * math.pi * f_ref)
        return FractionalZener(name, g_r, glassy, order, tau, float(t_ref_c), float(activation), source)

    t_m, f_m, g_m = modulus_point

    def mismatch(log_glassy: float) -> float:
        modulus = complex_shear_modulus(f_m, t_m, material_for(10.0**log_glassy), check_range=False)
        return math.log(abs(complex(modulus)) / g_m)

    try:
        log_glassy = brentq(mismatch, math.log10(g_m) + 0.05, math.log10(g_m) + 6.0)
    except ValueError as err:
        raise ViscoelasticError(f"no fractional Zener matches |G*| = {g_m} Pa at {t_m} C, {f_m} Hz") from err
    return material_for(10.0**log_glassy)


def complex_shear_modulus(
    frequency_hz: float | np.ndarray,
    temperature_c: float,
    material: FractionalZener | None = None,
    *,
    check_range: bool = True,
) -> np.ndarray:
    """Complex shear modulus G*(f, T) of the core material, Pa.

    Parameters
    ----------
    frequency_hz : float or ndarray, shape (F,)
        Frequencies, Hz (>= 0).
    temperature_c : float
        Temperature, degrees Celsius.
    material : FractionalZener, optional
        Defaults to :data:`DYAD_606`.
    check_range : bool
        Refuse temperatures outside :data:`VALID_TEMPERATURE_C` (the data range).

    Returns
    -------
    ndarray of complex, shape like ``frequency_hz``
        Storage modulus in the real part, loss modulus in the imaginary part, Pa.
    """
    material = DYAD_606 if material is None else material
    _check_temperature(temperature_c, check_range)
    freq = np.asarray(frequency_hz, dtype=float)
    if not np.all(np.isfinite(freq)) or np.any(freq < 0):
        raise ViscoelasticError(f"frequency_hz must be finite and >= 0 Hz, got {frequency_hz!r}")
    reduced = 2 * math.pi * freq * shift_factor(temperature_c, material) * material.relaxation_time_s
    x = (1j * reduced) ** material.fractional_order
    return (material.rubbery_shear_modulus_pa + material.glassy_shear_modulus_pa * x) / (1 + x)


def loss_factor(
    frequency_hz: float | np.ndarray,
    temperature_c: float,
    material: FractionalZener | None = None,
    *,
    check_range: bool = True,
) -> np.ndarray:
    """Loss factor eta = G'' / G' of the core material (dimensionless), shape like ``frequency_hz``."""
    modulus = complex_shear_modulus(frequency_hz, temperature_c, material, check_range=check_range)
    return modulus.imag / modulus.real


# --------------------------------------------------------------------------------------------
# Internal-variable series: GHM and ADF
# --------------------------------------------------------------------------------------------

GHM_OSCILLATOR_FREQUENCIES_HZ = tuple(
    float(f) for f in np.round(np.logspace(math.log10(0.2), math.log10(2000.0), 7), 4)
)
"""Default fixed GHM mini-oscillator natural frequencies, Hz: 7 log-spaced from 0.2 to 2000 Hz.

A decade beyond the 1-200 Hz fit band on each side; with critically damped oscillators this
fits DYAD-606 within about 1.2 % in modulus and 0.02 in loss factor from 10 to 60 C."""

GHM_DAMPING_RATIO = 1.0
"""Default damping ratio of every GHM mini-oscillator (critically damped)."""

ADF_RELAXATION_FREQUENCIES_HZ = tuple(
    float(f) for f in np.round(np.logspace(math.log10(0.15), math.log10(3000.0), 8), 4)
)
"""Default fixed ADF relaxation frequencies Omega_k / (2 pi), Hz: 8 log-spaced from 0.15 to 3000 Hz.

Fits DYAD-606 within about 0.5 % in modulus and 0.01 in loss factor over 1-200 Hz from 10 to 60 C."""

SERIES_KINDS = ("ghm", "adf")


@dataclass(frozen=True)
class CoreFit:
    """An internal-variable series fitted to the complex shear modulus at one temperature.

    ``kind == "ghm"`` (Golla-Hughes-McTavish mini-oscillators)::

        G(s) = G_0 (1 + sum_k alpha_k (s^2 + 2 zeta_k w_k s) / (s^2 + 2 zeta_k w_k s + w_k^2))

    ``kind == "adf"`` (anelastic displacement fields, Lesieutre and Bianchini 1995; first-order
    relaxations, the Prony series of a generalized Maxwell solid)::

        G(s) = G_0 (1 + sum_k alpha_k s / (s + w_k))

    Attributes
    ----------
    kind : str
        ``ghm`` or ``adf``.
    temperature_c : float
        Temperature of the fit, C.
    static_modulus_pa : float
        G_0 = G(0), Pa (the material's relaxed modulus).
    alphas : tuple of float
        alpha_k >= 0 (dimensionless), one per term.
    frequencies_hz : tuple of float
        w_k / (2 pi), Hz (fixed, not fitted).
    damping_ratios : tuple of float
        zeta_k for GHM (fixed, not fitted); empty for ADF.
    band_hz : (float, float)
        Frequency band of the fit, Hz.
    max_relative_error : float
        max |G_fit - G*| / |G*| over the band (fit diagnostic).
    max_loss_factor_error : float
        max |eta_fit - eta| over the band.
    """

    kind: str
    temperature_c: float
    static_modulus_pa: float
    alphas: tuple[float, ...]
    frequencies_hz: tuple[float, ...]
    damping_ratios: tuple[float, ...]
    band_hz: tuple[float, float]
    max_relative_error: float
    max_loss_factor_error: float

    @property
    def n_terms(self) -> int:
        """Number of series terms K."""
        return len(self.alphas)

    @property
    def high_frequency_modulus_pa(self) -> float:
        """G_0 (1 + sum alpha_k): the series modulus as s -> infinity, Pa."""
        return self.static_modulus_pa * (1.0 + sum(self.alphas))

    def modulus(self, s: complex | np.ndarray) -> np.ndarray:
        """Series modulus G(s) at Laplace variable(s) ``s`` (rad/s), Pa, shape (S,)."""
        basis = series_basis(self.kind, s, self.frequencies_hz, self.damping_ratios)
        return self.static_modulus_pa * (1.0 + np.asarray(self.alphas) @ basis)

    def modulus_at(self, frequency_hz: float | np.ndarray) -> np.ndarray:
        """Series modulus G(i 2 pi f) at frequencies ``frequency_hz`` (Hz), Pa."""
        return self.modulus(2j * math.pi * np.atleast_1d(np.asarray(frequency_hz, dtype=float)))


GHMFit = CoreFit
"""The result type of :func:`fit_ghm` (a :class:`CoreFit` with ``kind == "ghm"``)."""


def series_basis(kind: str, s: complex | np.ndarray, frequencies_hz, damping_ratios=()) -> np.ndarray:
    """Term functions h_k(s) of a GHM or ADF series, shape (K, S); see :class:`CoreFit`."""
    s = np.atleast_1d(np.asarray(s, dtype=complex))[None, :]
    omega = 2 * math.pi * np.asarray(frequencies_hz, dtype=float)[:, None]
    if kind == "adf":
        return s / (s + omega)
    if kind == "ghm":
        zeta = np.asarray(damping_ratios, dtype=float)[:, None]
        num = s**2 + 2 * zeta * omega * s
        return num / (num + omega**2)
    raise ViscoelasticError(f"series kind must be one of {SERIES_KINDS}, got {kind!r}")


def fit_ghm(
    temperature_c: float,
    material: FractionalZener | None = None,
    *,
    band_hz: tuple[float, float] = VALID_FREQUENCY_HZ,
    frequencies_hz: tuple[float, ...] = GHM_OSCILLATOR_FREQUENCIES_HZ,
    damping_ratio: float = GHM_DAMPING_RATIO,
    n_points: int = 80,
    check_range: bool = True,
) -> CoreFit:
    """Fit a GHM series (fixed mini-oscillators) to the complex shear modulus at one temperature.

    Parameters
    ----------
    temperature_c : float
        Temperature, C.
    material : FractionalZener, optional
        Defaults to :data:`DYAD_606`.
    band_hz : (float, float)
        Fit band, Hz; log-spaced points over it, each weighted by 1/|G*|.
    frequencies_hz : tuple of float
        Fixed mini-oscillator frequencies w_k / (2 pi), Hz (K terms).
    damping_ratio : float
        Fixed damping ratio of every mini-oscillator (> 0).
    n_points : int
        Number of fit frequencies (>= 2 K + 2).
    check_range : bool
        Refuse temperatures outside :data:`VALID_TEMPERATURE_C`.

    Returns
    -------
    CoreFit
        ``kind == "ghm"``; G_0 is the material's relaxed modulus, alpha_k >= 0 from non-negative
        least squares on the relative complex error, and the fit errors over the band.

    Raises
    ------
    ViscoelasticError
        For a bad band, oscillator set, damping ratio or temperature.
    """
    if not (isinstance(damping_ratio, (int, float)) and math.isfinite(damping_ratio) and damping_ratio > 0):
        raise ViscoelasticError(f"damping_ratio must be > 0, got {damping_ratio!r}")
    return _fit_series(
        "ghm",
        temperature_c,
        material,
        band_hz,
        frequencies_hz,
        (float(damping_ratio),),
        n_points,
        check_range,
    )


def fit_adf(
    temperature_c: float,
    material: FractionalZener | None = None,
    *,
    band_hz: tuple[float, float] = VALID_FREQUENCY_HZ,
    frequencies_hz: tuple[float, ...] = ADF_RELAXATION_FREQUENCIES_HZ,
    n_points: int = 80,
    check_range: bool = True,
) -> CoreFit:
    """Fit an ADF series (fixed relaxation frequencies) to the complex shear modulus.

    Same as :func:`fit_ghm` with first-order terms s / (s + w_k); returns ``kind == "adf"``.
    """
    return _fit_series("adf", temperature_c, material, band_hz, frequencies_hz, (), n_points, check_range)


def _fit_series(
    kind, temperature_c, material, band_hz, frequencies_hz, zeta, n_points, check_range
) -> CoreFit:
    material = DYAD_606 if material is None else material
    _check_temperature(temperature_c, check_range)
    try:
        lo, hi = (float(band_hz[0]), float(band_hz[1]))
    except (TypeError, ValueError, IndexError) as err:
        raise ViscoelasticError(f"band_hz must be (low, high) in Hz, got {band_hz!r}") from err
    if not (0 < lo < hi and math.isfinite(hi)):
        raise ViscoelasticError(f"band_hz must be (low, high) with 0 < low < high Hz, got {band_hz!r}")
    try:
        freqs_k = tuple(float(f) for f in frequencies_hz)
    except (TypeError, ValueError) as err:
        raise ViscoelasticError(f"frequencies_hz must be positive Hz values, got {frequencies_hz!r}") from err
    if not freqs_k or any(not (math.isfinite(f) and f > 0) for f in freqs_k):
        raise ViscoelasticError(f"frequencies_hz must be positive Hz values, got {frequencies_hz!r}")
    if n_points < 2 * len(freqs_k) + 2:
        raise ViscoelasticError(f"n_points must be >= {2 * len(freqs_k) + 2}, got {n_points}")
    zetas = zeta * len(freqs_k) if kind == "ghm" else ()
    freq = np.logspace(math.log10(lo), math.log10(hi), n_points)
    target = complex_shear_modulus(freq, temperature_c, material, check_range=check_range)
    basis = series_basis(kind, 2j * math.pi * freq, freqs_k, zetas)  # (K, F)
    # G_0 is the material's relaxed modulus (the exact static limit); unknowns c_k = G_0 alpha_k
    # >= 0 (a passive, hence stable, realization), residual relative to |G*|.
    g0 = float(material.rubbery_shear_modulus_pa)
    columns = basis / np.abs(target)[None, :]
    design = np.hstack([columns.real, columns.imag]).T
    residual0 = (target - g0) / np.abs(target)
    rhs = np.concatenate([residual0.real, residual0.imag])
    scale = np.linalg.norm(design, axis=0)
    coeffs, _ = nnls(design / scale, rhs)
    alphas = tuple(float(c) for c in coeffs / scale / g0)
    fit = CoreFit(kind, float(temperature_c), g0, alphas, freqs_k, zetas, (lo, hi), 0.0, 0.0)
    fitted = fit.modulus_at(freq)
    rel = float(np.max(np.abs(fitted - target) / np.abs(target)))
    eta_err = float(np.max(np.abs(fitted.imag / fitted.real - target.imag / target.real)))
    return CoreFit(kind, float(temperature_c), g0, alphas, freqs_k, zetas, (lo, hi), rel, eta_err)


def _check_temperature(temperature_c: float, check_range: bool) -> None:
    try:
        value = float(temperature_c)
    except (TypeError, ValueError) as err:
        raise ViscoelasticError(f"temperature_c must be a number in C, got {temperature_c!r}") from err
    if not math.isfinite(value):
        raise ViscoelasticError(f"temperature_c must be finite, got {temperature_c!r}")
    lo, hi = VALID_TEMPERATURE_C
    if check_range and not (lo <= value <= hi):
        raise ViscoelasticError(
            f"temperature_c = {value} C is outside the range {lo} to {hi} C covered by the core data"
        )


DYAD_606 = derive_fractional_zener(
    name="DYAD-606",
    rubbery_shear_modulus_pa=0.83e6 / 3.0,
    peak_loss_factor=1.0,
    peak_points=((21.0, 10.0), (38.0, 100.0), (54.0, 1000.0)),
    modulus_point=(20.0, 10.0, 20.0e6),
    source=(
        "Ver and Beranek, Noise and Vibration Control Engineering, 2nd ed. (2006), Table 14.1: "
        "loss peak 1.0 at 21 C/10 Hz, 38 C/100 Hz, 54 C/1000 Hz, rubbery E 0.83 MPa; "
        "paper Table 2: G 20 MPa at 20 C"
    ),
)
"""DYAD-606 (Soundcoat), derived at import from the documented facts (deterministic)."""

MATERIALS = {"DYAD-606": DYAD_606}
"""Built-in core materials by name (the name a stack file uses)."""
