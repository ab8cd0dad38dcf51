"""The map from diffraction loss to NLOS angle, θ̂_d = f(L_d) (the paper's eqs. 5–6).

This module holds the map (:class:`Calibration`, its geometry
:class:`CalibrationSetup`) and its file (``nlosloc-calibration/1``); the fit from
BTM is in :mod:`.calibfit`.

The paper reads the NLOS angle off the diffraction loss with a polynomial fitted to
Medwin's measured diffraction by wedges. We fit the same polynomial to the loss that
our BTM model (:mod:`nlosloc.sim.propagation.btm`) predicts for the geometry at hand,
which is the same physics and agrees with the UTD table of the physics notes to
0.05 dB.

Geometry
--------
A wedge of open angle θ_W (thin screen 2π, right-angled corner 3π/2), its edge
along z; plan angles θ are measured from the reference face ``face0`` through the
open region, as in :class:`nlosloc.sim.propagation.btm.WedgeGeometry` and
:class:`nlosloc.sim.world.Edge`. The receiver (the robot's array) is on the lit side at
distance r_R from the edge and at the angle θ_R = ψ from ``face0`` (ψ, the
``receiver_angle``, is the angle between the receiver's line of sight to the edge
and the face on its side). The shadow boundary is the continuation of the ray
receiver -> edge, at θ = ψ + π. A source at NLOS angle α into the shadow
(:func:`nlosloc.sim.world.nlos_angle`, positive into the shadow) is at

    θ_S = θ_R + π + α,    0 <= α <= θ_W - π - ψ,

at distance r_S from the edge, in the same horizontal plane (dz = 0). The mirror
image θ_R = θ_W - ψ, θ_S = θ_R - π - α gives the same loss. BTM is reciprocal, so
the loss is also unchanged when the roles (θ, r) of source and receiver are
swapped.

Loss
----
The front end measures the band average of M_r + 20 log10(L_r / L_d) - M_d
(:func:`nlosloc.audio.spectra.diffraction_loss` with ``mean=True``): the
diffracted level below a lossless path of the same length. The model's
counterpart is

    loss(f) = -20 log10(|H_btm(f)| (r_S + r_R))          (H in 1/m; free field 1/R)
    L = integral_band loss(f) df / (f_hi - f_lo)         (eq. 5, band-averaged)

on ``n_freq`` linearly spaced frequencies with trapezoid weights, as the front end
averages over linear FFT bins.

Default calibration
-------------------
``default_calibration.json`` beside this module is what the localizer uses when no
file is given: a thin screen (θ_W = 2π), r_R = 2 m, r_S = 1.5 m, ψ = 45°, band
500–8000 Hz, c = 343 m/s, α = 1°..89° in 1° steps, degree 5. It was made by::

    python -c "import nlosloc.likelihood.calibration as m; m.calibrate().to_json(m.default_path())"

and ``tests/test_calibration.py`` checks that regenerating it gives the same
coefficients within 1e-9.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.polynomial import polynomial as npoly

from nlosloc import __version__
from nlosloc.errors import NlosError
from nlosloc.io.files import atomic_text
from nlosloc.sim.propagation.btm import WedgeGeometry

__all__ = [
    "CALIBRATION_FORMAT",
    "Calibration",
    "CalibrationError",
    "CalibrationSetup",
    "default_calibration",
    "default_path",
    "load_calibration",
]

CALIBRATION_FORMAT = "nlosloc-calibration/1"
"""Format stamp written to, and required in, every calibration file."""


class CalibrationError(NlosError, ValueError):
    """A calibration file, or the settings of a calibration, is invalid."""


def _finite_number(value, name: str, positive: bool = False) -> float:
    """``value`` as a finite float (``> 0`` when ``positive``), else CalibrationError."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise CalibrationError(f"{name}: expected a number, got {value!r}")
    x = float(value)
    if not math.isfinite(x) or (positive and x <= 0.0):
        raise CalibrationError(
            f"{name}: expected a finite{' positive' if positive else ''} number, got {value!r}"
        )
    return x


def _float_tuple(values, name: str) -> tuple[float, ...]:
    """``values`` as a tuple of finite floats, else CalibrationError."""
    if isinstance(values, str | bytes) or not isinstance(values, Iterable):
        raise CalibrationError(f"{name}: expected a list of numbers, got {values!r}")
    out = []
    for i, v in enumerate(values):
        if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
            raise CalibrationError(f"{name}[{i}]: expected a number, got {v!r}")
        if not math.isfinite(float(v)):
            raise CalibrationError(f"{name}[{i}]: expected a finite number, got {v!r}")
        out.append(float(v))
    return tuple(out)


def check_geometry(wedge_angle, r_receiver, r_source, receiver_angle) -> None:
    """Validate a calibration geometry (see :class:`CalibrationSetup`), else CalibrationError."""
    w = _finite_number(wedge_angle, "wedge_angle")
    if not (np.pi < w <= 2.0 * np.pi + 1e-12):
        raise CalibrationError(
            f"wedge_angle: expected a convex edge's open angle in (180, 360] deg, "
            f"got {np.rad2deg(w):.3f} deg"
        )
    _finite_number(r_receiver, "r_receiver", positive=True)
    _finite_number(r_source, "r_source", positive=True)
    psi = _finite_number(receiver_angle, "receiver_angle")
    if not (0.0 <= psi < w - np.pi):
        raise CalibrationError(
            f"receiver_angle: expected [0, {np.rad2deg(w - np.pi):.3f}) deg for a "
            f"{np.rad2deg(w):.1f} deg wedge (else no shadow is left), "
            f"got {np.rad2deg(psi):.3f} deg"
        )


def calibration_layout(
    wedge_angle, r_receiver, r_source, receiver_angle, nlos_angle
) -> WedgeGeometry:
    """BTM geometry with θ_R = ψ and θ_S = ψ + π + α, α checked against θ_W - π - ψ."""
    a = _finite_number(nlos_angle, "nlos_angle")
    max_a = wedge_angle - np.pi - receiver_angle
    if not (0.0 <= a <= max_a + 1e-12):
        raise CalibrationError(
            f"nlos_angle: expected [0, {np.rad2deg(max_a):.3f}] deg for this geometry "
            f"(wedge {np.rad2deg(wedge_angle):.1f} deg, receiver "
            f"{np.rad2deg(receiver_angle):.3f} deg from its face), got {np.rad2deg(a):.3f} deg"
        )
    # θ_S = θ_R + π + α, θ_R = ψ   (module docstring)
    theta_s = min(receiver_angle + np.pi + a, wedge_angle)
    return WedgeGeometry(
        r_s=float(r_source),
        theta_s=float(theta_s),
        r_r=float(r_receiver),
        theta_r=float(receiver_angle),
        dz=0.0,
        wedge_angle=float(wedge_angle),
    )


@dataclass(frozen=True)
class CalibrationSetup:
    """Geometry, band and model settings one calibration curve is computed for.

    Attributes
    ----------
    wedge_angle : float
        Open wedge angle θ_W, radians, in ``(pi, 2 pi]`` (thin screen 2π,
        right-angled corner 3π/2).
    r_receiver, r_source : float
        Plan distances of the receiver and the source from the edge, metres (> 0).
    receiver_angle : float
        ψ = θ_R, the receiver's angle from the face on its side, radians, in
        ``[0, wedge_angle - pi)``.
    band : tuple of float
        ``(f_lo, f_hi)``, Hz, ``0 < f_lo < f_hi``.
    c : float
        Speed of sound, m/s.
    n_freq : int
        Number of linearly spaced frequencies in the band (>= 2).
    duration : float
        Length of the BTM impulse response transformed, seconds (the tail beyond
        it is dropped; the front end's 2 ms spectrum window changes the default
        calibration's loss by < 0.01 dB).
    """

    wedge_angle: float
    r_receiver: float
    r_source: float
    receiver_angle: float
    band: tuple[float, float]
    c: float
    n_freq: int = 32
    duration: float = 0.05

    def __post_init__(self):
        check_geometry(self.wedge_angle, self.r_receiver, self.r_source, self.receiver_angle)
        band = _float_tuple(self.band, "band")
        if len(band) != 2 or not (0.0 < band[0] < band[1]):
            raise CalibrationError(
                f"band: expected (f_lo, f_hi) with 0 < f_lo < f_hi Hz, got {self.band!r}"
            )
        object.__setattr__(self, "band", band)
        _finite_number(self.c, "c", positive=True)
        if isinstance(self.n_freq, bool) or not isinstance(self.n_freq, int | np.integer):
            raise CalibrationError(f"n_freq: expected an integer >= 2, got {self.n_freq!r}")
        if self.n_freq < 2:
            raise CalibrationError(f"n_freq: expected an integer >= 2, got {self.n_freq!r}")
        _finite_number(self.duration, "duration", positive=True)

    @property
    def max_nlos_angle(self) -> float:
        """Largest NLOS angle the geometry allows, θ_W - π - ψ, radians (source on a face)."""
        return float(self.wedge_angle - np.pi - self.receiver_angle)

    def freqs(self) -> np.ndarray:
        """The ``(n_freq,)`` linearly spaced frequencies of the band, Hz."""
        return np.linspace(self.band[0], self.band[1], int(self.n_freq))

    def wedge(self, nlos_angle: float) -> WedgeGeometry:
        """BTM geometry of a source at ``nlos_angle`` (radians) into the receiver's shadow.

        θ_R = ψ, θ_S = ψ + π + α (see the module docstring); raises
        CalibrationError when α is outside ``[0, max_nlos_angle]``.
        """
        return calibration_layout(
            self.wedge_angle, self.r_receiver, self.r_source, self.receiver_angle, nlos_angle
        )

    def to_dict(self) -> dict:
        """JSON-ready settings, keys with their units."""
        return {
            "wedge_angle_rad": float(self.wedge_angle),
            "r_receiver_m": float(self.r_receiver),
            "r_source_m": float(self.r_source),
            "receiver_angle_rad": float(self.receiver_angle),
            "band_hz": [float(self.band[0]), float(self.band[1])],
            "c_m_s": float(self.c),
            "n_freq": int(self.n_freq),
            "duration_s": float(self.duration),
        }


@dataclass(frozen=True)
class Calibration:
    """Polynomial map from the band-averaged diffraction loss to the NLOS angle.

    θ̂_d = f(L_d) = sum_k coefficients[k] L_d^k   (radians, L_d in dB; eq. 6's input)

    Attributes
    ----------
    coefficients : tuple of float
        Polynomial coefficients, lowest power first, rad / dB^k.
    loss_range : tuple of float
        ``(min, max)`` of the fitted losses, dB; outside it the inverse is clipped.
    angle_range : tuple of float
        ``(min, max)`` of the fitted NLOS angles, radians.
    residual_rms_deg : float
        RMS of fitted minus true angle over the fitted samples, degrees.
    setup : CalibrationSetup
        Geometry, band and model settings of the fit.
    samples_angle : tuple of float
        NLOS angles fitted, radians ``(N,)``.
    samples_loss : tuple of float
        Their predicted losses, dB ``(N,)``.
    nlosloc_version : str
        Version of nlosloc that made the fit.
    format : str
        File format stamp, ``CALIBRATION_FORMAT``.
    """

    coefficients: tuple[float, ...]
    loss_range: tuple[float, float]
    angle_range: tuple[float, float]
    residual_rms_deg: float
    setup: CalibrationSetup
    samples_angle: tuple[float, ...]
    samples_loss: tuple[float, ...]
    nlosloc_version: str = __version__
    format: str = CALIBRATION_FORMAT

    def __post_init__(self):
        if self.format != CALIBRATION_FORMAT:
            raise CalibrationError(
                f"format: expected {CALIBRATION_FORMAT!r}, got {self.format!r} (written by "
                f"nlosloc {self.nlosloc_version}; this is nlosloc {__version__})"
            )
        coef = _float_tuple(self.coefficients, "coefficients")
        if len(coef) < 2:
            raise CalibrationError(f"coefficients: expected at least 2, got {len(coef)}")
        object.__setattr__(self, "coefficients", coef)
        for name in ("loss_range", "angle_range"):
            lo_hi = _float_tuple(getattr(self, name), name)
            if len(lo_hi) != 2 or not lo_hi[0] < lo_hi[1]:
                raise CalibrationError(
                    f"{name}: expected (min, max) with min < max, got {getattr(self, name)!r}"
                )
            object.__setattr__(self, name, lo_hi)
        rms = _finite_number(self.residual_rms_deg, "residual_rms_deg")
        if rms < 0:
            raise CalibrationError(f"residual_rms_deg: expected >= 0, got {rms!r}")
        object.__setattr__(self, "residual_rms_deg", rms)
        if not isinstance(self.setup, CalibrationSetup):
            raise CalibrationError(f"setup: expected a CalibrationSetup, got {self.setup!r}")
        sa = _float_tuple(self.samples_angle, "samples_angle")
        sl = _float_tuple(self.samples_loss, "samples_loss")
        if len(sa) != len(sl):
            raise CalibrationError(
                f"samples: {len(sa)} angles but {len(sl)} losses; expected the same number"
            )
        object.__setattr__(self, "samples_angle", sa)
        object.__setattr__(self, "samples_loss", sl)
        if not isinstance(self.nlosloc_version, str):
            raise CalibrationError(
                f"nlosloc_version: expected a string, got {self.nlosloc_version!r}"
            )

    @property
    def degree(self) -> int:
        """Degree of the polynomial."""
        return len(self.coefficients) - 1

    def is_clipped(self, loss_db):
        """Whether a loss lies outside the fitted range (so its angle is clipped).

        Parameters
        ----------
        loss_db : float or array_like
            Band-averaged diffraction loss, dB, any shape.

        Returns
        -------
        bool or numpy.ndarray
            True where ``loss_db`` is below ``loss_range[0]`` or above
            ``loss_range[1]``; the shape of ``loss_db``.
        """
        x = np.asarray(loss_db, dtype=float)
        out = (x < self.loss_range[0]) | (x > self.loss_range[1])
        return bool(out) if out.ndim == 0 else out

    def angle(self, loss_db):
        """NLOS angle from the diffraction loss, θ̂_d = f(L_d) (the input of eq. 6).

        The loss is clipped to ``loss_range`` first (see :meth:`is_clipped`).

        Parameters
        ----------
        loss_db : float or array_like
            Band-averaged diffraction loss, dB, any shape, measured on
            ``setup.band`` (the front end's ``loss_db``).

        Returns
        -------
        float or numpy.ndarray
            NLOS angle, radians, positive into the shadow; the shape of ``loss_db``.
        """
        x = np.clip(np.asarray(loss_db, dtype=float), *self.loss_range)
        # θ̂_d = f(L_d) = sum_k c_k L_d^k
        out = npoly.polyval(x, self.coefficients)
        return float(out) if np.ndim(out) == 0 else out

    def slope(self, loss_db):
        """Slope d θ̂_d / d L_d at the (clipped) loss, rad/dB, the shape of ``loss_db``."""
        x = np.clip(np.asarray(loss_db, dtype=float), *self.loss_range)
        out = npoly.polyval(x, npoly.polyder(self.coefficients))
        return float(out) if np.ndim(out) == 0 else out

    def angle_std(self, loss_db, loss_std_db: float = 0.0):
        """Uncertainty of :meth:`angle`, radians.

        σ² = σ_fit² + (f'(L_c) σ_L)² + (f'(L_c) (L - L_c))²

        with σ_fit the fit's residual RMS, σ_L the measured loss's standard
        deviation and L_c the loss clipped to the fitted range (the last term,
        zero inside the range, is the extrapolation the clipping gave up).

        Parameters
        ----------
        loss_db : float or array_like
            Band-averaged diffraction loss, dB, any shape.
        loss_std_db : float or array_like
            Standard deviation of the measured loss, dB (>= 0), broadcast with
            ``loss_db``.

        Returns
        -------
        float or numpy.ndarray
            Standard deviation, radians; the broadcast shape.
        """
        x = np.asarray(loss_db, dtype=float)
        s_l = np.asarray(loss_std_db, dtype=float)
        if np.any(~np.isfinite(s_l)) or np.any(s_l < 0):
            raise CalibrationError(f"loss_std_db: expected finite values >= 0, got {loss_std_db!r}")
        xc = np.clip(x, *self.loss_range)
        d = np.asarray(self.slope(x))
        fit = np.deg2rad(self.residual_rms_deg)
        out = np.sqrt(fit**2 + (d * s_l) ** 2 + (d * (x - xc)) ** 2)
        return float(out) if out.ndim == 0 else out

    def to_dict(self) -> dict:
        """JSON-ready content of a ``nlosloc-calibration/1`` file."""
        return {
            "format": self.format,
            "generator": {"name": "nlosloc", "version": self.nlosloc_version},
            "description": (
                "NLOS angle (rad, positive into the shadow) = sum_k coefficients[k] * "
                "loss_db**k, loss_db the band-averaged BTM diffraction loss below free "
                "field at the same path length (dB); loss clipped to loss_range_db"
            ),
            "coefficients": list(self.coefficients),
            "loss_range_db": list(self.loss_range),
            "nlos_angle_range_rad": list(self.angle_range),
            "residual_rms_deg": self.residual_rms_deg,
            "setup": self.setup.to_dict(),
            "samples": {
                "nlos_angle_rad": list(self.samples_angle),
                "loss_db": list(self.samples_loss),
            },
        }

    def to_json(self, path) -> Path:
        """Write the calibration as a ``nlosloc-calibration/1`` JSON file.

        Parameters
        ----------
        path : str or pathlib.Path
            File to write (its folder must exist).

        Returns
        -------
        pathlib.Path
            The file written.
        """
        path = Path(path)
        text = json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n"
        try:
            atomic_text(path, text)
        except OSError as e:
            raise CalibrationError(f"{path}: cannot write calibration file: {e.strerror}") from e
        return path

    @classmethod
    def from_dict(cls, data: Mapping, source: str = "calibration") -> Calibration:
        """Validate and build a calibration from a file's content.

        Parameters
        ----------
        data : Mapping
            Content as written by :meth:`to_dict`.
        source : str
            Name of where it came from (a file name), prefixed to every error.

        Raises
        ------
        CalibrationError
            ``"<source>: <what was wrong>"``, on one line.
        """

        def need(table, key, where=""):
            if not isinstance(table, Mapping):
                raise CalibrationError(
                    f"{source}: {where.rstrip('.') or 'top level'}: "
                    f"expected a JSON object, got {type(table).__name__}"
                )
            if key not in table:
                raise CalibrationError(f"{source}: missing key {where + key!r}")
            return table[key]

        fmt = need(data, "format")
        gen = data.get("generator", {}) if isinstance(data, Mapping) else {}
        version = gen.get("version", "unknown") if isinstance(gen, Mapping) else "unknown"
        if fmt != CALIBRATION_FORMAT:
            raise CalibrationError(
                f"{source}: format: expected {CALIBRATION_FORMAT!r}, got {fmt!r} (written by "
                f"nlosloc {version}; this is nlosloc {__version__})"
            )
        try:
            s = need(data, "setup")
            n_freq = need(s, "n_freq", "setup.")
            setup = CalibrationSetup(
                wedge_angle=need(s, "wedge_angle_rad", "setup."),
                r_receiver=need(s, "r_receiver_m", "setup."),
                r_source=need(s, "r_source_m", "setup."),
                receiver_angle=need(s, "receiver_angle_rad", "setup."),
                band=need(s, "band_hz", "setup."),
                c=need(s, "c_m_s", "setup."),
                n_freq=n_freq,
                duration=need(s, "duration_s", "setup."),
            )
            samples = need(data, "samples")
            return cls(
                coefficients=need(data, "coefficients"),
                loss_range=need(data, "loss_range_db"),
                angle_range=need(data, "nlos_angle_range_rad"),
                residual_rms_deg=need(data, "residual_rms_deg"),
                setup=setup,
                samples_angle=need(samples, "nlos_angle_rad", "samples."),
                samples_loss=need(samples, "loss_db", "samples."),
                nlosloc_version=str(version),
            )
        except CalibrationError as e:
            msg = str(e)
            if msg.startswith(f"{source}: "):
                raise
            raise CalibrationError(f"{source}: {msg}") from None

    @classmethod
    def from_json(cls, path) -> Calibration:
        """Read and validate a ``nlosloc-calibration/1`` JSON file.

        Parameters
        ----------
        path : str or pathlib.Path
            The file.

        Returns
        -------
        Calibration

        Raises
        ------
        CalibrationError
            One line naming the file: unreadable, not JSON, wrong format stamp, a
            missing key, or a non-finite or ill-typed value.
        """
        path = Path(path)
        if path.exists() and not path.is_file():  # a FIFO would block, a device never end
            raise CalibrationError(f"{path}: cannot read calibration file: not a regular file")
        try:
            text = path.read_text()
        except OSError as e:
            raise CalibrationError(f"{path}: cannot read calibration file: {e.strerror}") from e
        except UnicodeDecodeError as e:
            raise CalibrationError(f"{path}: not a JSON file (not UTF-8 text)") from e
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise CalibrationError(
                f"{path}: not a JSON file ({e.msg} at line {e.lineno}, column {e.colno})"
            ) from None
        except (RecursionError, ValueError) as e:  # nested too deeply, a too long integer
            raise CalibrationError(f"{path}: not a JSON file ({str(e)[:80]})") from None
        if not isinstance(data, dict):
            raise CalibrationError(
                f"{path}: expected a JSON object at the top level, got {type(data).__name__}"
            )
        return cls.from_dict(data, source=str(path))


def default_path() -> Path:
    """Path of the built-in calibration file, ``default_calibration.json`` beside this module."""
    return Path(__file__).with_name("default_calibration.json")


def default_calibration() -> Calibration:
    """The built-in calibration (see the module docstring for how it was made)."""
    return Calibration.from_json(default_path())


def load_calibration(path=None) -> Calibration:
    """Read a calibration file, or the built-in one when ``path`` is None.

    Parameters
    ----------
    path : str or pathlib.Path, optional
        A ``nlosloc-calibration/1`` file.

    Returns
    -------
    Calibration
    """
    return default_calibration() if path is None else Calibration.from_json(path)
