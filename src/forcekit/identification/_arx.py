"""ARX models by least squares, and what every polynomial (ARX/ARMAX) model shares.

The model structure and its order convention are those of MATLAB's System
Identification Toolbox (``arx``/``armax`` with orders ``[na nb nc nk]``)::

    A(q) y(t) = B(q) u(t - nk) + C(q) e(t)

    A(q) = 1 + a1 q^-1 + ... + a_na q^-na
    B(q) = b1 + b2 q^-1 + ... + b_nb q^-(nb-1)      (nb coefficients, first at delay nk)
    C(q) = 1 + c1 q^-1 + ... + c_nc q^-nc           (C = 1 for ARX)

Polynomials are stored as NumPy coefficient arrays in powers of q^-1, like
MATLAB's ``idpoly``: ``A_ = [1, a1, .., a_na]``, ``B_ = [0]*nk + [b1, .., b_nb]``
(the delay as leading zeros), ``C_ = [1, c1, .., c_nc]``.  The parameter vector is
``[a1..a_na, b1..b_nb, c1..c_nc]`` (names ``"a1"``, ``"b1"``, ``"c1"``, ...).

Samples whose regressors reach before the start of the record (the first
``t0 = max(na, nk + nb - 1)``) are not used in the criterion, nor in the
one-step prediction fit; the one-step prediction returned for them assumes
zero past data.

References
----------
L. Ljung, *System Identification: Theory for the User*, 2nd ed., Prentice Hall,
1999: sec. 4.2 (ARX/ARMAX structures and their predictors), sec. 7.3 (least squares
for ARX), sec. 9.3 (parameter covariance lambda (Phi^T Phi)^-1).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from scipy import signal

from .._core.errors import NotFittedError, ParameterError
from ._base import Estimator

__all__ = ["ARX", "NotFittedError", "load_polynomial_model", "polynomial_model_to_mapping",
           "polynomial_model_from_mapping", "save_polynomial_model"]

#: Largest accepted condition number of the column-equilibrated regressor matrix.
MAX_CONDITION = 1e10


# --- helpers -------------------------------------------------------------------

def _order(owner: str, name: str, value: Any, minimum: int) -> int:
    """``value`` itself (stored as given, see :class:`Estimator`) if an integer >= minimum."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ParameterError(f"{owner}.{name} = {value!r}: expected an integer >= {minimum}")
    return value


def _siso(data: Any, owner: str) -> tuple[np.ndarray, np.ndarray, float]:
    """(u, y, Ts) of a single-input single-output data set as 1-D float arrays."""
    try:
        u = np.asarray(data.u, dtype=float)
        y = np.asarray(data.y, dtype=float)
        Ts = float(data.Ts)
    except AttributeError:
        raise ParameterError(f"{owner}: data = {type(data).__name__}: expected an IODataset "
                             "(with u, y and Ts)") from None
    u = u.reshape(len(u), -1)
    y = y.reshape(len(y), -1)
    if u.shape[1] != 1 or y.shape[1] != 1:
        raise ParameterError(f"{owner}: data has {u.shape[1]} input(s) and {y.shape[1]} "
                             "output(s): expected one of each (select the channels first)")
    if len(u) != len(y):
        raise ParameterError(f"{owner}: u has {len(u)} samples, y {len(y)}: expected equal")
    for name, x in (("u", u), ("y", y)):
        bad = np.flatnonzero(~np.isfinite(x[:, 0]))
        if bad.size:
            raise ParameterError(f"{owner}: data.{name}[{bad[0]}] = {float(x[bad[0], 0])}: "
                                 "expected finite samples")
    return u[:, 0], y[:, 0], Ts


def _lags(x: np.ndarray, lags: range, t0: int) -> np.ndarray:
    """Matrix whose column j is x(t - lags[j]) for t = t0 .. N-1 (needs t0 >= max lag)."""
    N = len(x)
    if len(lags) == 0:
        return np.empty((N - t0, 0))
    return np.stack([x[t0 - k:N - k] for k in lags], axis=1)


def _regressors(y: np.ndarray, u: np.ndarray, na: int, nb: int, nk: int, t0: int) -> np.ndarray:
    """ARX regressor rows phi(t) = [-y(t-1) .. -y(t-na), u(t-nk) .. u(t-nk-nb+1)], t >= t0."""
    return np.hstack([-_lags(y, range(1, na + 1), t0), _lags(u, range(nk, nk + nb), t0)])


def fit_percent_value(y: np.ndarray, yhat: np.ndarray) -> float:
    """``100 (1 - ||y - yhat|| / ||y - mean(y)||)`` (MATLAB ``compare``'s NRMSE fit)."""
    y = np.asarray(y, dtype=float).ravel()
    yhat = np.asarray(yhat, dtype=float).ravel()
    spread = np.linalg.norm(y - y.mean())
    if spread == 0:
        return math.nan
    return float(100.0 * (1.0 - np.linalg.norm(y - yhat) / spread))


# --- what ARX and ARMAX share --------------------------------------------------

class PolynomialModel(Estimator):
    """Base of :class:`ARX` and :class:`~forcekit.identification.ARMAX`: prediction,
    simulation, fit, transfer functions of a fitted ``A y = B u(t-nk) + C e`` model.

    An :class:`~forcekit.identification.Estimator`: :meth:`score` is the
    one-step prediction fit (%) of :meth:`fit_percent`.
    """

    structure = "polynomial"
    _fitted_attribute = "params_"
    #: ``structure`` -> class, filled as ARX and ARMAX are defined; the model files
    #: read it (so this module needs no import of ``_armax``, which imports it).
    _by_structure: ClassVar[dict[str, type[PolynomialModel]]] = {}
    na: int
    nb: int
    nc: int
    nk: int

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        PolynomialModel._by_structure[cls.structure] = cls

    # -- orders and parameters
    @property
    def orders(self) -> tuple[int, int, int, int]:
        """``(na, nb, nc, nk)`` in MATLAB's convention (Python ints)."""
        return (int(self.na), int(self.nb), int(self.nc), int(self.nk))

    @property
    def param_names(self) -> tuple[str, ...]:
        """``("a1", .., "b1", .., "c1", ..)``, the order of :attr:`params_`."""
        return (tuple(f"a{i}" for i in range(1, self.na + 1))
                + tuple(f"b{i}" for i in range(1, self.nb + 1))
                + tuple(f"c{i}" for i in range(1, self.nc + 1)))

    @property
    def _t0(self) -> int:
        return max(self.na, self.nk + self.nb - 1)

    def _set_params(self, theta: np.ndarray, covariance: np.ndarray, noise_variance: float,
                    Ts: float) -> None:
        na, nb = self.na, self.nb
        theta = np.array(theta, dtype=float)
        self.params_ = theta
        self.covariance_ = np.array(covariance, dtype=float)
        self.std_ = np.sqrt(np.clip(np.diag(self.covariance_), 0.0, None))
        self.noise_variance_ = float(noise_variance)
        self.A_ = np.concatenate([[1.0], theta[:na]])
        self.B_ = np.concatenate([np.zeros(self.nk), theta[na:na + nb]])
        self.C_ = np.concatenate([[1.0], theta[na + nb:]])
        self.Ts_ = float(Ts)
        for arr in (self.params_, self.covariance_, self.std_, self.A_, self.B_, self.C_):
            arr.setflags(write=False)

    def params_dict(self) -> dict[str, tuple[float, float]]:
        """``{name: (value, std)}`` of the fitted parameters."""
        self._check_fitted()
        return {n: (float(v), float(s)) for n, v, s in zip(self.param_names, self.params_, self.std_)}

    # -- prediction errors and predictions
    def residuals(self, data: Any) -> np.ndarray:
        """One-step prediction errors e(t) = (A y - B u(t-nk)) / C for t = t0 .. N-1.

        The filter 1/C starts from rest at t0 (the criterion the fit minimises).
        """
        self._check_fitted()
        u, y, _ = _siso(data, f"{type(self).__name__}.residuals")
        self._check_length(len(y), "residuals")
        v = signal.lfilter(self.A_, [1.0], y)[self._t0:] - signal.lfilter(self.B_, [1.0], u)[self._t0:]
        return signal.lfilter([1.0], self.C_, v)

    def predict(self, data: Any) -> np.ndarray:
        """One-step-ahead prediction yhat(t | t-1) = y(t) - e(t), all N samples.

        For ``t >= t0`` this is the predictor the fit minimised; the first ``t0``
        samples assume zero data before the record (and are left out of
        :meth:`fit_percent`).

        References
        ----------
        Ljung 1999, sec. 4.2 (the ARMAX predictor yhat = [1 - A/C] y + (B/C) u).
        """
        self._check_fitted()
        u, y, _ = _siso(data, f"{type(self).__name__}.predict")
        t0 = self._t0
        head = y[:t0] - signal.lfilter([1.0], self.C_, signal.lfilter(self.A_, [1.0], y[:t0])
                                       - signal.lfilter(self.B_, [1.0], u[:t0]))
        return np.concatenate([head, y[t0:] - self.residuals(data)])

    def _check_length(self, N: int, what: str) -> None:
        if N <= self._t0:
            raise ParameterError(f"{type(self).__name__}.{what}: {N} samples: expected more than "
                                 f"t0 = {self._t0} for orders {list(self.orders)}")

    # -- simulation
    def simulate(self, data: Any, *, initial: str = "zero") -> np.ndarray:
        """Noise-free simulation y_s = (B/A) u(t - nk).

        Parameters
        ----------
        data : IODataset or array_like
            The input: a data set (its ``u``) or the input samples themselves.
        initial : {"zero", "estimate"}
            ``"zero"``: start from rest (MATLAB ``idsim``).  ``"estimate"``: choose
            the initial filter state that best fits the measured ``data.y`` in least
            squares (MATLAB ``compare``'s default); needs a data set.

        Returns
        -------
        ndarray, shape (N,)
        """
        self._check_fitted()
        owner = f"{type(self).__name__}.simulate"
        if initial not in ("zero", "estimate"):
            raise ParameterError(f"{owner}: initial = {initial!r}: expected 'zero' or 'estimate'")
        if hasattr(data, "u"):
            u, y, _ = _siso(data, owner)
        else:
            if initial == "estimate":
                raise ParameterError(f"{owner}: initial = 'estimate' needs a data set with y")
            u = np.asarray(data, dtype=float).ravel()
            y = None
            if not np.all(np.isfinite(u)):
                bad = int(np.flatnonzero(~np.isfinite(u))[0])
                raise ParameterError(f"{owner}: u[{bad}] = {float(u[bad])}: expected finite samples")
        ys = signal.lfilter(self.B_, self.A_, u)
        if initial == "zero":
            return ys
        n = max(len(self.A_), len(self.B_)) - 1
        if n == 0:
            return ys
        # free responses of the direct-form-II-transposed state, one per basis vector
        free = signal.lfilter(self.B_, self.A_, np.zeros((n, len(u))), axis=1, zi=np.eye(n))[0].T
        z0, *_ = np.linalg.lstsq(free, y - ys, rcond=None)
        return ys + free @ z0

    def fit_percent(self, data: Any, kind: str = "prediction", *, initial: str = "estimate") -> float:
        """Fit (%) ``100 (1 - ||y - yhat|| / ||y - mean(y)||)`` on ``data``.

        Parameters
        ----------
        data : IODataset
        kind : {"prediction", "simulation"}
            One-step prediction (samples ``t >= t0``) or pure simulation (all samples).
        initial : {"estimate", "zero"}
            Initial state of the simulation (see :meth:`simulate`); unused for prediction.
        """
        self._check_fitted()
        if kind == "prediction":
            u, y, _ = _siso(data, f"{type(self).__name__}.fit_percent")
            return fit_percent_value(y[self._t0:], self.predict(data)[self._t0:])
        if kind == "simulation":
            u, y, _ = _siso(data, f"{type(self).__name__}.fit_percent")
            return fit_percent_value(y, self.simulate(data, initial=initial))
        raise ParameterError(f"{type(self).__name__}.fit_percent: kind = {kind!r}: expected "
                             "'prediction' or 'simulation'")

    def score(self, data: Any) -> float:
        """One-step prediction fit (%) on ``data``: ``fit_percent(data, "prediction")``.

        ``100 (1 - ||y - yhat|| / ||y - mean(y)||)`` over the samples ``t >= t0``
        with ``yhat(t | t-1)`` the predictor the fit minimised (MATLAB
        ``compare(data, model, 1)``); 100 is a perfect prediction.
        """
        return self.fit_percent(data, "prediction")

    # -- transfer functions
    def to_transfer_function(self, *, noise: bool = False):
        """The input-output model B/A (or the noise model C/A) as a discrete
        :class:`control.TransferFunction` with ``dt = Ts``."""
        import control

        self._check_fitted()
        num, den = (self.C_, self.A_) if noise else (self.B_, self.A_)
        n = max(len(num), len(den))
        # q^-1 coefficients padded to one length are the z coefficients, highest power first
        num = np.concatenate([num, np.zeros(n - len(num))])
        den = np.concatenate([den, np.zeros(n - len(den))])
        return control.tf(num, den, self.Ts_)

    def frequency_response(self, omega: Any) -> np.ndarray:
        """B(e^{-i w Ts}) / A(e^{-i w Ts}) at the angular frequencies ``omega`` (rad/s)."""
        self._check_fitted()
        omega = np.asarray(omega, dtype=float)
        zinv = np.exp(-1j * omega * self.Ts_)
        return np.polyval(self.B_[::-1], zinv) / np.polyval(self.A_[::-1], zinv)

    @property
    def poles_(self) -> np.ndarray:
        """Roots of A in the z plane."""
        self._check_fitted()
        return np.roots(self.A_) if self.na else np.empty(0, complex)

    @property
    def zeros_(self) -> np.ndarray:
        """Roots of B (without the delay) in the z plane."""
        self._check_fitted()
        b = np.trim_zeros(self.B_[self.nk:], "f")
        return np.roots(b) if len(b) > 1 else np.empty(0, complex)


class ARX(PolynomialModel):
    """ARX model ``A(q) y(t) = B(q) u(t - nk) + e(t)`` fitted by linear least squares.

    Orders follow MATLAB's ``arx(data, [na nb nk])``: ``A`` has ``na``
    coefficients after its leading 1, ``B`` has ``nb`` coefficients, the first
    acting at delay ``nk`` (``B_`` carries ``nk`` leading zeros).

    Parameters
    ----------
    na : int >= 0
    nb : int >= 1
    nk : int >= 0
        Input delay in samples (1: no direct feedthrough).

    Attributes
    ----------
    params_ : ndarray
        ``[a1..a_na, b1..b_nb]``.
    std_ : ndarray
        Standard deviations of :attr:`params_`.
    covariance_ : ndarray
        ``noise_variance_ (Phi^T Phi)^-1`` (Ljung 1999, sec. 9.3).
    noise_variance_ : float
        ``sum(e^2) / (N - t0 - d)``, d = na + nb.
    A_, B_, C_ : ndarray
        Polynomials in q^-1 (``C_ = [1.]``).
    Ts_ : float
        Sample time of the fitted data (s).
    condition_number_ : float
        Of the column-equilibrated regressor matrix.
    n_iter_ : int
        0 (a direct solution).
    converged_ : bool
        True.

    Raises
    ------
    ParameterError
        From :meth:`fit`: too few samples for the orders, a rank-deficient regressor
        (condition number above :data:`MAX_CONDITION`), NaN samples.

    References
    ----------
    Ljung 1999, sec. 4.2 (structure) and sec. 7.3 (least squares).
    """

    structure = "arx"

    def __init__(self, na: int, nb: int, nk: int = 1) -> None:
        self.na = _order("ARX", "na", na, 0)
        self.nb = _order("ARX", "nb", nb, 1)
        self.nk = _order("ARX", "nk", nk, 0)
        self.nc = 0

    def fit(self, data: Any) -> ARX:
        """Least-squares fit on ``data`` (an IODataset, one input, one output); returns self."""
        u, y, Ts = _siso(data, "ARX.fit")
        theta, e, cov, cond = least_squares_arx(y, u, self.na, self.nb, self.nk, owner="ARX.fit")
        d = self.na + self.nb
        lam = float(e @ e) / (len(e) - d)
        self._set_params(theta, lam * cov, lam, Ts)
        self.condition_number_ = cond
        self.n_iter_ = 0
        self.converged_ = True
        self.loss_ = float(e @ e) / len(e)
        self.n_samples_ = len(y)
        return self


def check_samples(owner: str, N: int, t0: int, d: int, orders: list[int]) -> None:
    """ParameterError unless N - t0 samples leave at least one degree of freedom over d."""
    if N - t0 <= d:
        raise ParameterError(f"{owner}: {N} samples are too few for orders {orders}: the "
                             f"criterion uses samples {t0}..{N - 1} ({max(N - t0, 0)}) and needs "
                             f"more than the {d} parameters (at least {t0 + d + 1} samples)")


def least_squares_arx(y: np.ndarray, u: np.ndarray, na: int, nb: int, nk: int, *,
                      owner: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(theta, residuals, (Phi^T Phi)^-1, condition number) of the ARX least squares.

    Raises ParameterError for too few samples or a rank-deficient regressor.
    """
    t0 = max(na, nk + nb - 1)
    d = na + nb
    check_samples(owner, len(y), t0, d, [na, nb, nk])
    Phi = _regressors(y, u, na, nb, nk, t0)
    norms = np.linalg.norm(Phi, axis=0)
    safe = np.where(norms > 0, norms, 1.0)
    U, s, Vt = np.linalg.svd(Phi / safe, full_matrices=False)
    cond = math.inf if (np.any(norms == 0) or s[-1] == 0) else float(s[0] / s[-1])
    if not cond <= MAX_CONDITION:
        raise ParameterError(
            f"{owner}: the regressor matrix of orders [na nb nk] = {[na, nb, nk]} is rank "
            f"deficient: condition number {cond:.3g} > {MAX_CONDITION:.0e} (is the input "
            "persistently exciting and non-constant? lower the orders)")
    theta = (Vt.T @ ((U.T @ y[t0:]) / s)) / norms
    inv = (Vt.T / s**2) @ Vt / np.outer(norms, norms)
    return theta, y[t0:] - Phi @ theta, inv, cond


# --- model files ---------------------------------------------------------------

def polynomial_model_to_mapping(model: PolynomialModel, *, source: str | None = None) -> dict[str, Any]:
    """The ``{"model": {...}}`` tables of a polynomial model file (see :func:`save_polynomial_model`)."""
    model._check_fitted()
    na, nb, nc, nk = model.orders
    table: dict[str, Any] = {
        "structure": model.structure,
        "Ts": model.Ts_,
        "orders": {"na": na, "nb": nb, "nc": nc, "nk": nk},
        "A": [float(x) for x in model.A_],
        "B": [float(x) for x in model.B_],
        "C": [float(x) for x in model.C_],
        "noise_variance": model.noise_variance_,
        "params": {n: {"value": v, "std": s} for n, (v, s) in model.params_dict().items()},
    }
    if source is not None:
        table["source"] = str(source)
    return {"model": table}


def save_polynomial_model(model: PolynomialModel, path, *, source: str | None = None):
    """Write a fitted ARX/ARMAX model as TOML (atomically).

    Format::

        [model]
        structure = "armax"            # or "arx"
        Ts = 0.01                      # sample time (s)
        A = [1.0, a1, .., a_na]        # coefficients in powers of q^-1
        B = [0.0, .., b1, .., b_nb]    # nk leading zeros, then nb coefficients
        C = [1.0, c1, .., c_nc]        # [1.0] for ARX
        noise_variance = 1e-6          # lambda, variance of e
        source = "..."                 # optional free text

        [model.orders]                 # MATLAB's [na nb nc nk]
        na = 4
        nb = 2
        nc = 2
        nk = 1

        [model.params.a1]              # one table per parameter; informational
        value = -2.9
        std = 0.01

    :func:`load_polynomial_model` reads ``structure``, ``Ts``, ``orders`` and the
    polynomials ``A``, ``B``, ``C`` back (``params`` and the standard deviations
    are informational; the covariance matrix is not stored).
    """
    import tomli_w

    from .._core.io import atomic_write_text

    return atomic_write_text(path, tomli_w.dumps(polynomial_model_to_mapping(model, source=source)))


def polynomial_model_from_mapping(table: dict[str, Any], *, where: str = "model") -> PolynomialModel:
    """A fitted ARX/ARMAX estimator from the tables :func:`polynomial_model_to_mapping` writes.

    The covariance is unknown after a round trip: ``covariance_`` and ``std_`` are NaN.
    """
    from .._core.errors import ScenarioError

    def bad(key: str, value: Any, expected: str) -> ScenarioError:
        return ScenarioError(f"{where}.{key} = {value!r}: expected {expected}")

    t = table.get("model", table)
    structure = t.get("structure")
    if structure not in ("arx", "armax"):
        raise bad("structure", structure, "'arx' or 'armax'")
    orders = t.get("orders")
    if not isinstance(orders, dict):
        raise bad("orders", orders, "a table with na, nb, nc, nk")
    try:
        na, nb, nc, nk = (orders[k] for k in ("na", "nb", "nc", "nk"))
    except KeyError as exc:
        raise bad("orders", orders, f"a table with na, nb, nc, nk (missing {exc})") from None
    try:
        Ts = float(t["Ts"])
    except (KeyError, TypeError, ValueError):
        raise bad("Ts", t.get("Ts"), "a number > 0") from None
    if not Ts > 0 or not math.isfinite(Ts):
        raise bad("Ts", Ts, "a number > 0")
    try:
        if structure == "arx":
            model: PolynomialModel = ARX(na, nb, nk)
        else:
            model = PolynomialModel._by_structure["armax"](na, nb, nc, nk)
    except ParameterError as exc:
        raise ScenarioError(f"{where}.orders: {exc}") from None
    if structure == "arx" and nc != 0:
        raise bad("orders.nc", nc, "0 for an ARX model")
    polys = {}
    for key, length, lead in (("A", na + 1, 1.0), ("B", nk + nb, None), ("C", nc + 1, 1.0)):
        try:
            arr = np.array(t[key], dtype=float)
        except (KeyError, TypeError, ValueError):
            raise bad(key, t.get(key), f"a list of {length} numbers") from None
        if arr.shape != (length,) or not np.all(np.isfinite(arr)):
            raise bad(key, t.get(key), f"a list of {length} finite numbers")
        if lead is not None and arr[0] != lead:
            raise bad(f"{key}[0]", float(arr[0]), "1.0 (a monic polynomial)")
        if key == "B" and np.any(arr[:nk] != 0):
            raise bad("B", t[key], f"{nk} leading zeros (the delay nk = {nk})")
        polys[key] = arr
    theta = np.concatenate([polys["A"][1:], polys["B"][nk:], polys["C"][1:]])
    lam = t.get("noise_variance", math.nan)
    model._set_params(theta, np.full((len(theta), len(theta)), math.nan),
                      float(lam) if isinstance(lam, (int, float)) else math.nan, Ts)
    model.n_iter_, model.converged_ = 0, True
    return model


def load_polynomial_model(path) -> PolynomialModel:
    """Read a file written by :func:`save_polynomial_model` into a fitted estimator."""
    from .._core.io import read_toml

    return polynomial_model_from_mapping(read_toml(path, "model"), where=f"{path}: model")
