"""Third-party identification packages on the benchmark's ARMAX [4 2 2 1] data (optional).

Imports nothing of forcekit: it runs in forcekit's environment when the packages are
importable there, or, as a script, in a separate environment that has them (SysIdentPy
pins an older NumPy than forcekit's), reading the data from an ``.npz`` file and
printing JSON:

    python _thirdparty_identification.py DATA.npz N ROUNDS

Every fit returns ``[a1..a4, b1, b2, c1, c2]`` in forcekit's convention (A y = B u + C e,
``B = b1 q^-1 + b2 q^-2``); NaN where the package estimates no such coefficient.

* SIPPY (``sippy_unipi``), ARMAX ``OPT``: the prediction-error criterion minimised with
  CasADi/IPOPT (the same estimate as forcekit's ARMAX); ``ILLS``: its iterative linear
  least squares (an approximation of it). Orders ``[4, 2, 2, 0]``: SIPPY's delay 0 is
  forcekit's nk = 1.
* SysIdentPy, ``FROLS`` with a degree-1 polynomial basis, ylag 4, xlag 2, the 6 terms
  fixed (it selects exactly y(k-1..4), u(k-1..2)) and extended least squares
  (``LeastSquares(unbiased=True)``, elag 2): a different estimator of the A and B
  coefficients of the same structure (C is not returned).
"""

from __future__ import annotations

import json
import sys
from importlib import metadata
import time
import warnings

import numpy as np

ORDERS = (4, 2, 2, 1)


def available() -> list[str]:
    """The packages of this module importable here."""
    names = []
    for mod in ("sippy_unipi", "sysidentpy"):
        try:
            __import__(mod)
        except Exception:  # noqa: BLE001 - missing or broken: not benchmarked
            continue
        names.append(mod)
    return names


def _sippy(u, y, mod):
    from sippy_unipi import system_identification

    na, nb, nc, nk = ORDERS
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = system_identification(y, u, "ARMAX", ARMAX_orders=[na, nb, nc, nk - 1], ARMAX_mod=mod,
                                  tsample=0.01)
    a = np.asarray(m.DENOMINATOR[0][0], float)[1:na + 1]
    b = np.asarray(m.NUMERATOR[0][0], float)[:nb]
    c = np.asarray(m.NUMERATOR_H[0][0], float)[1:nc + 1]
    return np.concatenate([a, b, c])


def _sysidentpy(u, y):
    from sysidentpy.basis_function import Polynomial
    from sysidentpy.model_structure_selection import FROLS
    from sysidentpy.parameter_estimation import LeastSquares

    na, nb, nc, _ = ORDERS
    m = FROLS(order_selection=False, n_terms=na + nb, ylag=na, xlag=nb, elag=nc,
              estimator=LeastSquares(unbiased=True), basis_function=Polynomial(degree=1),
              model_type="NARMAX")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m.fit(X=u.reshape(-1, 1), y=y.reshape(-1, 1))
    # regressor codes: 1000 + k is y(k - k), 2000 + k is u(k - k); y(k) = sum theta_i x_i
    theta = np.full(na + nb + nc, np.nan)
    for (code,), value in zip(np.asarray(m.final_model).tolist(), np.ravel(m.theta)):
        kind, lag = divmod(int(code), 1000)
        if kind == 1 and 1 <= lag <= na:
            theta[lag - 1] = -value
        elif kind == 2 and 1 <= lag <= nb:
            theta[na + lag - 1] = value
    return theta


#: (package, estimator, fit(u, y)); the slow OPT fit is timed in fewer rounds.
FITS = [
    ("sippy_unipi", "ARMAX OPT (prediction error, CasADi/IPOPT)", lambda u, y: _sippy(u, y, "OPT")),
    ("sippy_unipi", "ARMAX ILLS (iterative linear least squares)", lambda u, y: _sippy(u, y, "ILLS")),
    ("sysidentpy", "FROLS, degree 1, extended least squares", _sysidentpy),
]


def run(u, y, rounds):
    """[{package, version, estimator, t (median s), rounds, theta}] for the importable packages."""
    have = set(available())
    out = []
    for package, estimator, fit in FITS:
        if package not in have:
            continue
        fit(u[:500], y[:500])                             # first call: the package's imports
        n = 1 if "OPT" in estimator else rounds
        times, theta = [], None
        for _ in range(n):
            t0 = time.perf_counter()
            theta = fit(u, y)
            times.append(time.perf_counter() - t0)
        try:
            version = metadata.version(package.replace("_", "-"))
        except metadata.PackageNotFoundError:
            version = "?"
        out.append({"package": package, "version": version,
                    "estimator": estimator, "t": float(np.median(times)), "rounds": n,
                    "theta": [None if not np.isfinite(x) else float(x) for x in theta],
                    "numpy": np.__version__})
    return out


if __name__ == "__main__":
    path, N, rounds = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    z = np.load(path)
    print(json.dumps(run(z[f"u{N}"], z[f"y{N}"], rounds)))
