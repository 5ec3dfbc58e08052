"""Small linear-programming helpers on polyhedra ``{x : G x + g >= 0}``.

Used to validate partitions (empty or overlapping cells), to find on which side
of a hyperplane a cell lies, to find the shared facets of neighbouring cells and
to pick sample points inside cells.  All tests are made in a unit frame: rows
are normalised and coordinates divided by the largest distance of a bounding
hyperplane from the origin, so the tolerances do not depend on the units.

The linear programs are memoised on the exact bytes of their data
(:func:`memoised_lp`): a robust certificate and a safe-gain map rebuild and
check the same normalised partition at every corner and every point, and an LP
is a deterministic function of its data, so a repeated one is looked up, never
approximated.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.optimize import linprog

__all__ = ["normalise", "interior_ball", "side", "side_lp", "implied_side", "RADIUS_TOL", "memoised_lp", "LP_CACHE_SIZE"]

#: A cell (or facet) is empty unless it holds a ball of this radius in the unit frame.
RADIUS_TOL = 1e-7
#: Linear programs remembered per memoised function (least recently used dropped).
LP_CACHE_SIZE = 4096


def _frozen(x) -> tuple:
    """An argument as a hashable key: numbers as they are, arrays by shape and exact bytes."""
    if x is None or isinstance(x, (bool, int, float, str)):
        return ("value", x)
    if isinstance(x, tuple):
        return ("tuple", tuple(_frozen(v) for v in x))
    a = np.ascontiguousarray(x, dtype=float)
    return ("array", a.shape, a.tobytes())


def _thawed(key: tuple):
    if key[0] == "value":
        return key[1]
    if key[0] == "tuple":
        return tuple(_thawed(v) for v in key[1])
    return np.frombuffer(key[2], dtype=float).reshape(key[1]).copy()


def _copied(value):
    if isinstance(value, np.ndarray):
        return value.copy()
    if isinstance(value, tuple):
        return tuple(_copied(v) for v in value)
    return value


def memoised_lp(fn):
    """Memoise a pure function of arrays and numbers on the exact bytes of its arguments.

    Arguments are converted to float64 (as the LP solver sees them), keyed by
    shape and bytes, and rebuilt from the key for the call, so the cached
    answer is the one the call with these very numbers gives; arrays in the
    answer are copied out, so callers may modify them.
    """
    @functools.lru_cache(maxsize=LP_CACHE_SIZE)
    def cached(args: tuple, kwargs: tuple):
        return fn(*(_thawed(a) for a in args), **{k: _thawed(v) for k, v in kwargs})

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        key = (tuple(_frozen(a) for a in args), tuple(sorted((k, _frozen(v)) for k, v in kwargs.items())))
        return _copied(cached(*key))

    wrapper.cache_info = cached.cache_info
    wrapper.cache_clear = cached.cache_clear
    return wrapper


def normalise(G: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows divided by the norm of their normal: ``(G / |G_k|, g / |G_k|)``."""
    norms = np.linalg.norm(G, axis=1)
    return G / norms[:, None], g / norms


def _frame(g: np.ndarray) -> float:
    return max(1.0, float(np.max(np.abs(g)))) if g.size else 1.0


@memoised_lp
def interior_ball(G: np.ndarray, g: np.ndarray, *, on: np.ndarray | None = None,
                  cap: float = 1.0) -> tuple[float, np.ndarray | None, float]:
    """Largest ball (Chebyshev centre) inside ``{G x + g >= 0}``, capped at ``cap``.

    Parameters
    ----------
    G, g : ndarray (m, n), (m,)
        The polyhedron; rows need not be normalised.
    on : ndarray (n+1,), optional
        A hyperplane ``[h, h0]``: the ball is then taken inside the hyperplane
        (relative interior of a facet), with row norms projected onto it.
    cap : float
        Radius cap in the unit frame (unbounded cells report ``cap``).

    Returns
    -------
    radius : float
        In the unit frame (coordinates divided by the largest |g_k|/|G_k|, at
        least 1); ``<= RADIUS_TOL`` means empty (or lower-dimensional).
    centre : ndarray (n,) or None
        The centre in the original coordinates (None if the LP failed).
    frame : float
        The unit of the unit frame: radius * frame is the radius in the
        original coordinates.
    """
    n = G.shape[1]
    Gn, gn = normalise(G, g) if G.shape[0] else (G, g)
    eq = None
    if on is not None:
        hn = np.asarray(on, float) / np.linalg.norm(on[:n])
        eq = hn
    s = _frame(np.concatenate([gn, [eq[n]] if eq is not None else []]))
    gs = gn / s
    if eq is not None:
        h = eq[:n]
        norms = np.linalg.norm(Gn - np.outer(Gn @ h, h), axis=1)
    else:
        norms = np.ones(Gn.shape[0])
    c = np.zeros(n + 1)
    c[-1] = -1.0
    A_ub = np.hstack([-Gn, norms[:, None]]) if Gn.shape[0] else None
    b_ub = gs if Gn.shape[0] else None
    kw = {}
    if eq is not None:
        kw = {"A_eq": np.append(eq[:n], 0.0)[None, :], "b_eq": np.array([-eq[n] / s])}
    res = linprog(c, A_ub=A_ub, b_ub=b_ub, bounds=[(None, None)] * n + [(None, cap)],
                  method="highs", **kw)
    if res.status != 0:
        return -np.inf, None, s
    return float(res.x[-1]), res.x[:n] * s, s


def implied_side(G: np.ndarray, g: np.ndarray, hyperplane: np.ndarray) -> int | None:
    """The side of :func:`side` when a row of the cell parallel to the hyperplane decides it.

    A normalised row ``u . x + g_r >= 0`` with ``u = +-h`` (exactly) puts the
    whole cell on one side of ``h . x + h0 = 0`` when the plane lies beyond
    the row (``h0 >= g_r``, resp. ``h0 + g_r <= 0``); the other side then meets
    the cell in at most a face, and the cell's own Chebyshev ball, in the frame
    that also holds ``h0``, shows the side holding it is nonempty.  None when
    no row decides (crossing planes, a plane inside the cell's slab, or a ball
    too near the tolerance): the LPs of :func:`side` decide then.
    """
    h = np.asarray(hyperplane, float)
    n = G.shape[1]
    if not G.shape[0]:
        return None
    hn = h / np.linalg.norm(h[:n])
    Gn, gn = normalise(G, g)
    sign = None
    for k in range(Gn.shape[0]):
        if np.array_equal(Gn[k], hn[:n]) and hn[n] >= gn[k]:
            sign = 1
        elif np.array_equal(Gn[k], -hn[:n]) and hn[n] + gn[k] <= 0.0:
            sign = -1
        if sign is not None:
            break
    if sign is None:
        return None
    radius, _, frame = interior_ball(G, g)
    if radius * frame / _frame(np.append(gn, sign * hn[n])) > 2.0 * RADIUS_TOL:
        return sign
    return None


def side_lp(G: np.ndarray, g: np.ndarray, hyperplane: np.ndarray) -> int:
    """:func:`side` by its two LPs always (the reference of the cheap test)."""
    h = np.asarray(hyperplane, float)
    n = G.shape[1]
    plus = interior_ball(np.vstack([G, h[None, :n]]), np.append(g, h[n]))[0] > RADIUS_TOL
    minus = interior_ball(np.vstack([G, -h[None, :n]]), np.append(g, -h[n]))[0] > RADIUS_TOL
    if plus and minus:
        return 0
    return 1 if plus else -1


def side(G: np.ndarray, g: np.ndarray, hyperplane: np.ndarray) -> int:
    """On which side of ``h.x + h0 = 0`` the cell lies: +1, -1, or 0 if it cuts the cell.

    A parallel row of the cell decides it without an LP (:func:`implied_side`);
    otherwise two LPs (:func:`side_lp`).
    """
    cheap = implied_side(G, g, hyperplane)
    return side_lp(G, g, hyperplane) if cheap is None else cheap
