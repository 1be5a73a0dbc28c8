"""Piecewise polynomials in time: the continuous trajectory type.

A :class:`PiecewisePolynomial` holds ``P`` pieces of degree ``n`` in ``D`` dimensions.
Piece ``p`` covers ``[breaks[p], breaks[p + 1]]`` and is written in the power basis of
its *local* time ``tau = t - breaks[p]``, lowest degree first — the layout Crazyswarm's
``uav_trajectories`` uses, so export (:mod:`filmplan.export`) is a plain copy.

Evaluation is vectorised: one ``searchsorted`` finds the pieces, Horner's rule evaluates
all samples and dimensions at once. Times outside ``[t0, t1]`` are clamped, so a finished
trajectory holds its end point (and a derivative holds its end value).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

__all__ = ["PiecewisePolynomial"]


def _frozen(a: Any) -> np.ndarray:
    arr = np.array(a, dtype=float, copy=True)
    arr.setflags(write=False)
    return arr


def _knots(times: Any, points: Any, name: str = "points") -> tuple[np.ndarray, np.ndarray]:
    """Check interpolation input: ``times`` (K,) strictly increasing, ``points`` (K, D)."""
    t = np.asarray(times, dtype=float)
    x = np.asarray(points, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"times must be a 1D array of at least 2 values, got shape {t.shape}")
    if x.ndim != 2 or x.shape[0] != t.size or x.shape[1] == 0:
        raise ValueError(
            f"{name} must have shape (K, D) = ({t.size}, D) with D >= 1, got {x.shape}"
        )
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x))):
        raise ValueError(f"times and {name} must be finite")
    if np.any(np.diff(t) <= 0):
        raise ValueError("times must be strictly increasing")
    return t, x


@dataclass(frozen=True, slots=True, kw_only=True)
class PiecewisePolynomial:
    """A piecewise polynomial trajectory ``R -> R^D``.

    Parameters
    ----------
    breaks : numpy.ndarray
        Shape ``(P + 1,)``, strictly increasing piece boundaries [s]. Stored read-only.
    coeffs : numpy.ndarray
        Shape ``(P, D, n + 1)``: ``coeffs[p, d, k]`` multiplies ``tau**k`` in piece ``p``,
        dimension ``d``, with local time ``tau = t - breaks[p]`` [s]; the unit is the
        unit of dimension ``d`` (e.g. [m] or [rad]) per ``s**k``. Stored read-only.

    Raises
    ------
    ValueError
        If the shapes do not match, a value is not finite, or the breaks do not
        strictly increase.

    Examples
    --------
    >>> pp = PiecewisePolynomial.linear([0.0, 1.0, 3.0], [[0.0, 0.0], [1.0, 2.0], [3.0, 2.0]])
    >>> pp.pieces, pp.dims, pp.degree, pp.duration
    (2, 2, 1, 3.0)
    >>> pp(2.0).tolist()
    [2.0, 2.0]
    >>> pp.derivative()(0.5).tolist()
    [1.0, 2.0]
    >>> pp(10.0).tolist()  # held at the end
    [3.0, 2.0]
    """

    breaks: np.ndarray
    coeffs: np.ndarray

    def __post_init__(self) -> None:
        breaks = _frozen(self.breaks)
        coeffs = _frozen(self.coeffs)
        if breaks.ndim != 1 or breaks.size < 2:
            raise ValueError(
                f"breaks must be a 1D array of at least 2 times, got shape {breaks.shape}"
            )
        if coeffs.ndim != 3 or coeffs.shape[0] != breaks.size - 1 or 0 in coeffs.shape:
            raise ValueError(
                f"coeffs must have shape (P, D, n + 1) = ({breaks.size - 1}, D, n + 1) "
                f"with D >= 1 and n >= 0, got {coeffs.shape}"
            )
        if not np.all(np.isfinite(breaks)):
            raise ValueError("breaks must be finite")
        if not np.all(np.isfinite(coeffs)):
            raise ValueError("coeffs must be finite")
        if np.any(np.diff(breaks) <= 0):
            raise ValueError("breaks must be strictly increasing")
        object.__setattr__(self, "breaks", breaks)
        object.__setattr__(self, "coeffs", coeffs)

    # Arrays make the generated __eq__/__hash__ ambiguous; compare and hash by value.
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, PiecewisePolynomial):
            return NotImplemented
        return bool(
            np.array_equal(self.breaks, other.breaks) and np.array_equal(self.coeffs, other.coeffs)
        )

    def __hash__(self) -> int:
        return hash((self.breaks.tobytes(), self.coeffs.shape, self.coeffs.tobytes()))

    # ----------------------------------------------------------------- properties
    @property
    def pieces(self) -> int:
        """Number of pieces ``P``."""
        return int(self.coeffs.shape[0])

    @property
    def dims(self) -> int:
        """Number of dimensions ``D``."""
        return int(self.coeffs.shape[1])

    @property
    def degree(self) -> int:
        """Polynomial degree ``n`` (the same for every piece)."""
        return int(self.coeffs.shape[2]) - 1

    @property
    def t0(self) -> float:
        """Start time [s]."""
        return float(self.breaks[0])

    @property
    def t1(self) -> float:
        """End time [s]."""
        return float(self.breaks[-1])

    @property
    def duration(self) -> float:
        """``t1 - t0`` [s]."""
        return self.t1 - self.t0

    # ----------------------------------------------------------------- evaluation
    def __call__(self, t: Any) -> np.ndarray:
        """Evaluate at time(s) ``t``.

        Parameters
        ----------
        t : float or array_like
            Time(s) [s]. Values outside ``[t0, t1]`` are clamped to the nearest end.

        Returns
        -------
        numpy.ndarray
            Shape ``(D,)`` for a scalar ``t``, else ``t.shape + (D,)``.

        Raises
        ------
        ValueError
            If a time is not finite.
        """
        tt = np.asarray(t, dtype=float)
        flat = tt.reshape(-1)
        if not np.all(np.isfinite(flat)):
            raise ValueError("evaluation times must be finite")
        flat = np.clip(flat, self.breaks[0], self.breaks[-1])
        # side="right" puts an interior break into the piece it starts; the last break
        # would start piece P, which does not exist, so clip it back to P - 1.
        idx = np.searchsorted(self.breaks, flat, side="right") - 1
        np.clip(idx, 0, self.pieces - 1, out=idx)
        tau = (flat - self.breaks[idx])[:, None]
        c = self.coeffs[idx]  # (T, D, n + 1)
        out = c[:, :, -1].copy()
        for k in range(self.degree - 1, -1, -1):
            out *= tau
            out += c[:, :, k]
        return out.reshape(tt.shape + (self.dims,))

    def sample(self, times: Any) -> np.ndarray:
        """Evaluate at an array of times.

        Parameters
        ----------
        times : array_like
            Shape ``(T,)`` [s]; clamped to ``[t0, t1]``. A scalar counts as ``T = 1``.

        Returns
        -------
        numpy.ndarray
            Shape ``(T, D)``.
        """
        return self(np.atleast_1d(np.asarray(times, dtype=float)))

    # ----------------------------------------------------------------- calculus
    def derivative(self, order: int = 1) -> PiecewisePolynomial:
        """The exact ``order``-th time derivative.

        Parameters
        ----------
        order : int
            Derivative order, ``>= 0`` (0 returns ``self``).

        Returns
        -------
        PiecewisePolynomial
            Degree ``max(n - order, 0)``; units per ``s**order``.

        Raises
        ------
        ValueError
            If ``order`` is negative or not an integer.
        """
        if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 0:
            raise ValueError(f"order must be a non-negative integer, got {order!r}")
        c = np.asarray(self.coeffs)
        for _ in range(int(order)):
            n = c.shape[2] - 1
            if n == 0:
                c = np.zeros_like(c)
                break
            c = c[:, :, 1:] * np.arange(1, n + 1, dtype=float)
        if c is self.coeffs:
            return self
        return PiecewisePolynomial(breaks=self.breaks, coeffs=c)

    def continuity_error(self, order: int) -> float:
        """Largest jump of the ``order``-th derivative at the interior breaks.

        Parameters
        ----------
        order : int
            Derivative order, ``>= 0`` (0 checks the values themselves).

        Returns
        -------
        float
            ``max |f^(order)(b-) - f^(order)(b+)|`` over interior breaks ``b`` and all
            dimensions; 0.0 for a single piece.
        """
        d = self.derivative(order)
        if d.pieces < 2:
            return 0.0
        h = np.diff(d.breaks)[:-1]  # length of every piece but the last
        left = d.coeffs[:-1]  # (P - 1, D, m + 1), evaluated at its end tau = h
        powers = h[:, None] ** np.arange(d.degree + 1)  # (P - 1, m + 1)
        end = np.einsum("pdk,pk->pd", left, powers)
        start = d.coeffs[1:, :, 0]
        return float(np.max(np.abs(end - start)))

    # ----------------------------------------------------------------- copies
    def with_degree(self, n: int) -> PiecewisePolynomial:
        """The same polynomial written with degree ``n`` (zero-padded coefficients).

        Parameters
        ----------
        n : int
            Target degree, ``>= degree``.

        Returns
        -------
        PiecewisePolynomial
            ``self`` if ``n == degree``.

        Raises
        ------
        ValueError
            If ``n < degree`` (that would drop terms).
        """
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < self.degree:
            raise ValueError(f"n must be an integer >= degree {self.degree}, got {n!r}")
        if n == self.degree:
            return self
        pad = ((0, 0), (0, 0), (0, int(n) - self.degree))
        return PiecewisePolynomial(breaks=self.breaks, coeffs=np.pad(self.coeffs, pad))

    def shifted(self, dt: float) -> PiecewisePolynomial:
        """The same trajectory ``dt`` later: ``g(t) = f(t - dt)``.

        Parameters
        ----------
        dt : float
            Time shift [s]; may be negative.

        Returns
        -------
        PiecewisePolynomial
        """
        dt = float(dt)
        if not np.isfinite(dt):
            raise ValueError(f"dt must be finite, got {dt}")
        return replace(self, breaks=self.breaks + dt)

    def window(self, t0: float, t1: float) -> PiecewisePolynomial:
        """The trajectory restricted to ``[t0, t1]``.

        Parameters
        ----------
        t0, t1 : float
            ``self.t0 <= t0 < t1 <= self.t1`` [s] (to within 1e-9 s).

        Returns
        -------
        PiecewisePolynomial
            Equal to ``self`` on ``[t0, t1]``; a first piece cut inside is re-expanded
            about ``t0`` (exact Taylor shift).

        Raises
        ------
        ValueError
            If the interval is empty or not inside ``[t0, t1]`` of ``self``.

        Examples
        --------
        >>> pp = PiecewisePolynomial.linear([0.0, 2.0], [[0.0], [4.0]])
        >>> w = pp.window(0.5, 1.5)
        >>> w.t0, w.t1, w(1.0).tolist()
        (0.5, 1.5, [2.0])
        """
        t0, t1 = float(t0), float(t1)
        eps = 1e-9 * max(1.0, abs(self.t1))
        if not (self.t0 - eps <= t0 < t1 <= self.t1 + eps):
            raise ValueError(
                f"window [{t0}, {t1}] must be a non-empty part of [{self.t0}, {self.t1}]"
            )
        k = int(np.searchsorted(self.breaks, t0 + eps, side="right")) - 1
        j = int(np.searchsorted(self.breaks, t1 - eps, side="left"))
        k = min(max(k, 0), self.pieces - 1)
        j = max(j, k + 1)  # a window shorter than the tolerance still has its piece
        coeffs = np.array(self.coeffs[k:j])
        delta = t0 - self.breaks[k]
        if abs(delta) > eps:
            n = self.degree
            shift = np.zeros((n + 1, n + 1))
            for i in range(n + 1):
                for r in range(i + 1):
                    shift[r, i] = math.comb(i, r) * delta ** (i - r)
            coeffs[0] = coeffs[0] @ shift.T
        breaks = np.concatenate([[t0], self.breaks[k + 1 : j], [t1]])
        return PiecewisePolynomial(breaks=breaks, coeffs=coeffs)

    def concatenate(self, other: PiecewisePolynomial) -> PiecewisePolynomial:
        """This trajectory followed by ``other``.

        Parameters
        ----------
        other : PiecewisePolynomial
            Same ``dims``; must start where ``self`` ends (``other.t0 == self.t1`` to
            within 1e-9 s). Continuity of values is *not* required or checked — use
            :meth:`continuity_error` on the result.

        Returns
        -------
        PiecewisePolynomial
            ``pieces = self.pieces + other.pieces``, degree the larger of the two.

        Raises
        ------
        ValueError
            If the dimensions differ or ``other`` does not start at ``self.t1``.
        """
        if not isinstance(other, PiecewisePolynomial):
            raise ValueError(f"other must be a PiecewisePolynomial, got {type(other).__name__}")
        if other.dims != self.dims:
            raise ValueError(f"dims differ: {self.dims} and {other.dims}")
        gap = other.t0 - self.t1
        if abs(gap) > 1e-9 * max(1.0, abs(self.t1)):
            raise ValueError(f"other must start at t1 = {self.t1!r} s, got t0 = {other.t0!r} s")
        n = max(self.degree, other.degree)
        a, b = self.with_degree(n), other.with_degree(n)
        # Local-time coefficients do not depend on where the piece sits, so snapping
        # other's breaks onto self.t1 changes nothing but the tiny gap.
        breaks = np.concatenate([self.breaks, self.t1 + (other.breaks[1:] - other.t0)])
        return PiecewisePolynomial(breaks=breaks, coeffs=np.concatenate([a.coeffs, b.coeffs]))

    # ----------------------------------------------------------------- construction
    @classmethod
    def linear(cls, times: Any, points: Any) -> PiecewisePolynomial:
        """Piecewise-linear interpolation (degree 1).

        Parameters
        ----------
        times : array_like
            Shape ``(K,)``, ``K >= 2``, strictly increasing [s].
        points : array_like
            Shape ``(K, D)``: the value at each time (e.g. [m]).

        Returns
        -------
        PiecewisePolynomial
            ``K - 1`` pieces through every point; C0.

        Raises
        ------
        ValueError
            On a shape mismatch, non-finite input or non-increasing times.
        """
        t, x = _knots(times, points)
        slope = np.diff(x, axis=0) / np.diff(t)[:, None]
        return cls(breaks=t, coeffs=np.stack([x[:-1], slope], axis=-1))

    @classmethod
    def hermite(
        cls, times: Any, points: Any, velocities: Any, accelerations: Any = None
    ) -> PiecewisePolynomial:
        """Hermite interpolation: cubic (C1), or quintic (C2) with accelerations.

        Parameters
        ----------
        times : array_like
            Shape ``(K,)``, ``K >= 2``, strictly increasing [s].
        points : array_like
            Shape ``(K, D)``: values at the times (e.g. [m]).
        velocities : array_like
            Shape ``(K, D)``: first derivatives at the times (e.g. [m/s]).
        accelerations : array_like, optional
            Shape ``(K, D)``: second derivatives (e.g. [m/s^2]). Given, the pieces are
            quintic and the result is C2; omitted, cubic and C1.

        Returns
        -------
        PiecewisePolynomial
            ``K - 1`` pieces matching every given value and derivative at the times.

        Raises
        ------
        ValueError
            On a shape mismatch, non-finite input or non-increasing times.

        Examples
        --------
        >>> pp = PiecewisePolynomial.hermite([0.0, 1.0], [[0.0], [1.0]], [[0.0], [0.0]])
        >>> pp.coeffs[0, 0].tolist()  # 3 t^2 - 2 t^3, the smoothstep
        [0.0, 0.0, 3.0, -2.0]
        """
        t, p = _knots(times, points)
        _, v = _knots(t, velocities, "velocities")
        if v.shape != p.shape:
            raise ValueError(f"velocities must have shape {p.shape}, got {v.shape}")
        h = np.diff(t)[:, None]  # (K - 1, 1)
        p0, p1, v0, v1 = p[:-1], p[1:], v[:-1], v[1:]
        dp = p1 - p0
        if accelerations is None:
            c2 = (3.0 * dp / h - 2.0 * v0 - v1) / h
            c3 = (-2.0 * dp / h + v0 + v1) / h**2
            return cls(breaks=t, coeffs=np.stack([p0, v0, c2, c3], axis=-1))
        _, a = _knots(t, accelerations, "accelerations")
        if a.shape != p.shape:
            raise ValueError(f"accelerations must have shape {p.shape}, got {a.shape}")
        a0, a1 = a[:-1], a[1:]
        c3 = (20.0 * dp - (8.0 * v1 + 12.0 * v0) * h - (3.0 * a0 - a1) * h**2) / (2.0 * h**3)
        c4 = (-30.0 * dp + (14.0 * v1 + 16.0 * v0) * h + (3.0 * a0 - 2.0 * a1) * h**2) / (
            2.0 * h**4
        )
        c5 = (12.0 * dp - 6.0 * (v1 + v0) * h - (a0 - a1) * h**2) / (2.0 * h**5)
        return cls(breaks=t, coeffs=np.stack([p0, v0, 0.5 * a0, c3, c4, c5], axis=-1))
