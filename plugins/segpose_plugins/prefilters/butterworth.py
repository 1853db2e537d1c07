"""The ``butterworth`` prefilter: zero-lag (forward–backward) Butterworth low-pass, gap-aware."""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any, ClassVar, TypeGuard

import numpy as np
import scipy.signal
from numpy.typing import NDArray

import segpose
from segpose import MarkerTrajectories, ParameterError, Prefilter

from . import _cutoff

#: Largest designed order accepted (higher orders are numerically pointless here).
MAX_ORDER = 10
SHORT_SEGMENT_CHOICES = ("raw", "nan")


def _is_number(v: Any) -> TypeGuard[float]:
    return isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool)


def double_pass_design_cutoff(cutoff_hz: float, order: int, rate: float) -> float:
    """Return the design cutoff whose zero-lag (double-pass) response is −3 dB at ``cutoff_hz``.

    Run twice, a Butterworth filter of order N designed at f_d has
    ``|H(f)|² = 1 / (1 + (tan(πf/fs) / tan(πf_d/fs))^(2N))``; it is −3 dB (``|H|² = 1/√2``)
    at ``cutoff_hz`` when ``tan(πf_d/fs) = tan(π cutoff_hz/fs) / C`` with
    ``C = (√2 − 1)^(1/(2N))``. For N = 2, C = 0.802: Winter's correction ``f_d = fc / 0.802``,
    which this equals at frequencies well below Nyquist (the tangent is the digital,
    bilinear-exact form).

    Parameters
    ----------
    cutoff_hz : float, Hz
        The wanted −3 dB frequency of the zero-lag result, below ``rate / 2``.
    order : int
        Order N of the designed filter (of each pass).
    rate : float, Hz
        Sampling rate.

    Returns
    -------
    float
        The design cutoff ``f_d`` in Hz of each pass (above ``cutoff_hz``; it may
        reach or pass the Nyquist frequency for a high ``cutoff_hz``).
    """
    C = (math.sqrt(2.0) - 1.0) ** (1.0 / (2 * order))
    return rate / math.pi * math.atan(math.tan(math.pi * cutoff_hz / rate) / C)


def _runs(visible: NDArray[np.bool_]) -> list[tuple[int, int]]:
    v = np.concatenate([[False], visible, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(v))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]


class ButterworthPrefilter(Prefilter):
    """Zero-lag Butterworth low-pass of each marker coordinate (``scipy.signal.sosfiltfilt``).

    Parameters
    ----------
    cutoff_hz : float or "residual", default 6.0
        Cutoff frequency in Hz: the design cutoff of each pass (where the zero-lag result is
        −6 dB), or, with ``correct_double_pass=True``, the −3 dB frequency of the zero-lag
        result. ``"residual"``: chosen per trial by Winter's residual analysis
        (:func:`._cutoff.residual_cutoff`), then used as a numeric cutoff would be.
    order : int, default 2
        Order N of the designed filter (scipy's ``N``), 1 … 10. Run forward and backward,
        the result has zero phase and the magnitude of an order-2N filter (``|H|²``):
        a "4th-order zero-lag Butterworth" in the biomechanics literature is ``order=2``.
    correct_double_pass : bool, default False
        Move the design cutoff so that the double pass is −3 dB at ``cutoff_hz``
        (Winter's ``fc / 0.802`` for N = 2; see :func:`double_pass_design_cutoff`).
    short_segments : {"raw", "nan"}, default "raw"
        Gap-free stretches too short for sosfiltfilt's padding (≤ ``3 (2 n_sections + 1)``
        frames, 15 for order 2) are returned unfiltered ("raw") or as NaN ("nan").

    Notes
    -----
    Gaps: a marker is missing where any of its coordinates is NaN; each gap-free stretch
    of a marker is filtered on its own (markers sharing a stretch are filtered together),
    so a gap never spreads NaN; missing samples stay NaN. On gap-free data the output is
    exactly ``sosfiltfilt(butter(order, fc, output="sos", fs=rate), x, axis=0)``.
    """

    name = "butterworth"
    fills_gaps: ClassVar[bool] = False
    channel_independent: ClassVar[bool] = True
    plugin_notes: ClassVar[str] = (
        "order = the designed order N of each pass (scipy's); forward-backward doubles it:\n"
        "zero phase, |H|^2, rolls off like a 2N-order filter, and is -6 dB at cutoff_hz.\n"
        "correct_double_pass=True moves the design cutoff so the zero-lag result is -3 dB at\n"
        "cutoff_hz (Winter's fc/0.802 for N=2). cutoff_hz='residual': Winter's residual\n"
        "analysis. Gap-free stretches are filtered separately; gaps stay NaN."
    )

    def __init__(
        self,
        cutoff_hz: float | str = 6.0,
        order: int = 2,
        correct_double_pass: bool = False,
        short_segments: str = "raw",
    ) -> None:
        self.cutoff_hz = cutoff_hz
        self.order = order
        self.correct_double_pass = correct_double_pass
        self.short_segments = short_segments

    def _err(self, parameter: str, message: str) -> ParameterError:
        return ParameterError(self.name, parameter, message)

    def validate(self) -> None:
        """Check the parameters (the cutoff against Nyquist is checked in :meth:`apply`).

        Raises
        ------
        ~segpose.errors.ParameterError
            If ``cutoff_hz`` is neither a positive finite number nor
            ``"residual"``, ``order`` is not an integer 1 … :data:`MAX_ORDER`,
            ``correct_double_pass`` is not a bool, or ``short_segments`` is not
            ``"raw"`` or ``"nan"``.
        """
        c = self.cutoff_hz
        if c != "residual" and not (_is_number(c) and math.isfinite(c) and c > 0):
            raise self._err(
                "cutoff_hz", f"must be a positive number of Hz or 'residual', got {c!r}"
            )
        if not isinstance(self.order, int | np.integer) or isinstance(self.order, bool):
            raise self._err("order", f"must be an integer 1 … {MAX_ORDER}, got {self.order!r}")
        if not 1 <= int(self.order) <= MAX_ORDER:
            raise self._err("order", f"must be 1 … {MAX_ORDER} (designed order), got {self.order}")
        if not isinstance(self.correct_double_pass, bool | np.bool_):
            raise self._err(
                "correct_double_pass", f"must be True or False, got {self.correct_double_pass!r}"
            )
        if self.short_segments not in SHORT_SEGMENT_CHOICES:
            raise self._err(
                "short_segments",
                f"must be one of {SHORT_SEGMENT_CHOICES}, got {self.short_segments!r}",
            )

    def sos(self, cutoff_hz: float, rate: float) -> NDArray[np.float64]:
        """Return the second-order sections of one pass for a requested ``cutoff_hz`` at ``rate``.

        Parameters
        ----------
        cutoff_hz : float, Hz
            The requested cutoff (a number, not ``"residual"``); with
            ``correct_double_pass`` the design cutoff is moved as in
            :func:`double_pass_design_cutoff`.
        rate : float, Hz
            Sampling rate of the data to filter.

        Returns
        -------
        ndarray, shape (n_sections, 6)
            The low-pass design in scipy's ``sos`` format (``n_sections`` =
            ``ceil(order / 2)``), a fresh copy the caller may modify.

        Raises
        ------
        ~segpose.errors.ParameterError
            If ``cutoff_hz``, or the corrected design cutoff, is not below the
            Nyquist frequency ``rate / 2``.
        """
        if cutoff_hz >= rate / 2:
            raise self._err(
                "cutoff_hz", f"{cutoff_hz:g} Hz is not below the Nyquist frequency {rate / 2:g} Hz"
            )
        fd = (
            double_pass_design_cutoff(cutoff_hz, int(self.order), rate)
            if self.correct_double_pass
            else cutoff_hz
        )
        if fd >= rate / 2:
            raise self._err(
                "cutoff_hz",
                f"{cutoff_hz:g} Hz needs a design cutoff of {fd:g} Hz after the double-pass "
                f"correction, not below the Nyquist frequency {rate / 2:g} Hz",
            )
        return _butter_sos(int(self.order), float(fd), float(rate)).copy()

    def cutoff_for(self, markers: MarkerTrajectories) -> float:
        """Return the cutoff used on ``markers`` (the residual analysis result if so configured).

        Parameters
        ----------
        markers : MarkerTrajectories
            The trajectories to be filtered (only read by the residual analysis).

        Returns
        -------
        float
            The cutoff in Hz: ``cutoff_hz`` itself, or the frequency Winter's
            residual analysis picks for ``markers`` when ``cutoff_hz="residual"``.

        Raises
        ------
        ~segpose.errors.ParameterError
            If a parameter is invalid (see :meth:`validate`).
        """
        self.validate()
        if self.cutoff_hz == "residual":
            return _cutoff.residual_cutoff(markers, lambda fc: self._filter(markers, fc))
        return float(self.cutoff_hz)  # type: ignore[arg-type]

    def _filter(self, markers: MarkerTrajectories, cutoff_hz: float) -> NDArray[np.float64]:
        sos = self.sos(cutoff_hz, markers.rate)
        x = markers.positions
        T, n, _ = x.shape
        if not np.isnan(x).any():  # the common case: one call, exactly sosfiltfilt
            if T <= _padlen(sos):
                return x.copy() if self.short_segments == "raw" else np.full_like(x, np.nan)
            return scipy.signal.sosfiltfilt(sos, x.reshape(T, 3 * n), axis=0).reshape(T, n, 3)
        vis = markers.visible
        out = np.full_like(x, np.nan)
        by_run: dict[tuple[int, int], list[int]] = {}
        for i in range(n):
            for run in _runs(vis[:, i]):
                by_run.setdefault(run, []).append(i)
        pad = _padlen(sos)
        for (a, b), members in by_run.items():
            seg = x[a:b, members, :]
            if b - a <= pad:
                if self.short_segments == "raw":
                    out[a:b, members, :] = seg
                continue
            L = b - a
            out[a:b, members, :] = scipy.signal.sosfiltfilt(
                sos, seg.reshape(L, 3 * len(members)), axis=0
            ).reshape(L, len(members), 3)
        return out

    def apply(self, markers: MarkerTrajectories) -> MarkerTrajectories:
        """Apply the zero-lag low-pass to ``markers`` (the input is not modified).

        Parameters
        ----------
        markers : MarkerTrajectories
            The trajectories to filter, NaN where a marker is missing.

        Returns
        -------
        MarkerTrajectories
            The filtered positions, same markers, frames, rate and units. A
            missing sample (any coordinate NaN) is NaN in all three coordinates;
            a gap-free stretch too short to filter is left raw or set to NaN as
            ``short_segments`` says.

        Raises
        ------
        ~segpose.errors.ParameterError
            If a parameter is invalid, or the cutoff is not below the Nyquist
            frequency of ``markers.rate``.
        """
        return markers.with_positions(self._filter(markers, self.cutoff_for(markers)))


@lru_cache(maxsize=256)
def _butter_sos(order: int, design_hz: float, rate: float) -> NDArray[np.float64]:
    # the design costs as much as filtering a short trial: cache it
    return scipy.signal.butter(order, design_hz, output="sos", fs=rate)


def _padlen(sos: NDArray[np.float64]) -> int:
    """sosfiltfilt's default padding length; a segment must be longer than this."""
    n_sections = sos.shape[0]
    return 3 * (2 * n_sections + 1 - min(int((sos[:, 2] == 0).sum()), int((sos[:, 5] == 0).sum())))


@segpose.hookimpl
def segpose_register_prefilters(register):  # type: ignore[no-untyped-def]
    """Register :class:`ButterworthPrefilter`.

    Parameters
    ----------
    register : callable
        The registry's callback ``register(cls)`` for
        :class:`segpose.base.Prefilter` subclasses; called once, with
        :class:`ButterworthPrefilter`.
    """
    register(ButterworthPrefilter)
