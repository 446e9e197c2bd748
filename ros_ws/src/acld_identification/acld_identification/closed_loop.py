"""Is the voltage a feedback of the output? A test for closed-loop data.

In open loop the control voltage is an independent excitation: given its own past and the
speaker's, the tip displacement (now and in the past) does not help predict it. A controller
makes the voltage a function of the measured output. The test compares two least-squares
predictions of v(k), from

    H0:  v(k-1..k-p), s(k..k-p)                          (p = ``LAGS``)
    H1:  the same and y(k..k-p),

by the F statistic of the extra regressors (Granger causality from y to v). Closed loop is
declared when the F test rejects H0 at ``ALPHA`` (1e-6: no false alarm in practice on white,
independent excitation) and y explains at least ``MIN_EXPLAINED`` (5 %) of the voltage's
residual variance (so that a tiny but significant coupling in hour-long data is not called a
controller). Without a ``control_voltage`` input there is no loop to test.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from scipy.stats import f as f_dist

LAGS = 10
ALPHA = 1e-6
MIN_EXPLAINED = 0.05
#: Above this explained fraction the voltage is all feedback: no excitation of its own.
NO_EXCITATION = 0.99
#: The test uses at most this many samples from the start of the record (5 minutes at 200 Hz):
#: plenty for an F test, and an hour-long record costs no more.
MAX_SAMPLES = 60_000


@dataclass(frozen=True)
class LoopTest:
    """Outcome of the closed-loop test.

    Attributes
    ----------
    closed : bool
    tested : bool
        False when the data have no control_voltage input.
    f_statistic, p_value : float
    explained : float
        Fraction of the voltage's H0 residual variance that the output explains (0..1).
    """

    closed: bool
    tested: bool
    f_statistic: float = float("nan")
    p_value: float = float("nan")
    explained: float = 0.0

    def describe(self) -> str:
        if not self.tested:
            return "not tested (no control_voltage input)"
        return (
            f"the tip displacement explains {100 * self.explained:.1f} % of the control voltage "
            f"(F = {self.f_statistic:.3g}, p = {self.p_value:.2g})"
        )

    def as_dict(self) -> dict:
        return {
            "closed": self.closed,
            "tested": self.tested,
            "f_statistic": self.f_statistic,
            "p_value": self.p_value,
            "explained": self.explained,
            "description": self.describe(),
        }


def _lagged(x: np.ndarray, lags: range, start: int, stop: int) -> np.ndarray:
    return np.column_stack([x[start - lag : stop - lag] for lag in lags])


def _nested_rss(X: np.ndarray, first: int, target: np.ndarray) -> tuple[float, float]:
    """Residual sums of squares of ``target`` on the first ``first`` columns of ``X`` and on all.

    One QR of [X, target] gives both (the trailing entries of its last column: nested least
    squares), instead of a least-squares solve per model; rank-deficient regressors fall back
    to the minimum-norm solves.
    """
    k = X.shape[1]
    R = scipy.linalg.qr(np.column_stack([X, target]), mode="r", overwrite_a=True, check_finite=False)[0]
    diagonal = np.abs(np.diag(R)[:k])
    if diagonal.min() > 1e-10 * diagonal.max():
        tail = R[first : k + 1, k]
        return float(np.sum(tail**2)), float(tail[-1] ** 2)
    X0 = X[:, :first]
    rss0 = float(np.sum((target - X0 @ np.linalg.lstsq(X0, target, rcond=None)[0]) ** 2))
    rss1 = float(np.sum((target - X @ np.linalg.lstsq(X, target, rcond=None)[0]) ** 2))
    return rss0, rss1


def detect(signals, lags: int = LAGS, alpha: float = ALPHA) -> LoopTest:
    """Test ``signals`` (:class:`acld_identification.preprocessing.Signals`) for a closed loop."""
    if "control_voltage" not in signals.inputs:
        return LoopTest(False, False)
    iv = signals.inputs.index("control_voltage")
    others = [i for i in range(len(signals.inputs)) if i != iv]
    rows0, rows1, targets = [], [], []
    budget = MAX_SAMPLES
    for seg_u, seg_y in zip(signals.u, signals.y, strict=True):
        if budget <= 4 * lags:
            break
        seg_u, seg_y = seg_u[:, :budget], seg_y[:, :budget]
        n = seg_y.shape[1]
        budget -= n
        if n <= 4 * lags:
            continue
        v = seg_u[iv]
        base = [_lagged(v, range(1, lags + 1), lags, n)]
        base += [_lagged(seg_u[i], range(0, lags + 1), lags, n) for i in others]
        extra = [_lagged(seg_y[j], range(0, lags + 1), lags, n) for j in range(seg_y.shape[0])]
        rows0.append(np.hstack(base))
        rows1.append(np.hstack(extra))
        targets.append(v[lags:n])
    if not targets:
        return LoopTest(False, False)
    X0 = np.vstack(rows0)
    X1 = np.hstack([X0, np.vstack(rows1)])
    target = np.concatenate(targets)
    rss0, rss1 = _nested_rss(X1, X0.shape[1], target)
    extra_columns = X1.shape[1] - X0.shape[1]
    dof = target.size - X1.shape[1]
    if rss0 <= 0 or dof <= 0:
        return LoopTest(False, False)
    statistic = ((rss0 - rss1) / extra_columns) / (max(rss1, 1e-300) / dof)
    p_value = float(f_dist.sf(statistic, extra_columns, dof))
    explained = max(0.0, (rss0 - rss1) / rss0)
    closed = p_value < alpha and explained >= MIN_EXPLAINED
    return LoopTest(bool(closed), True, float(statistic), p_value, float(explained))
