"""``robust-lmi``: paper 3's robust estimator of vehicle speed from wheel speed and motor torque.

The service runs the synthesised linear estimator only (:mod:`railobs.synthesis`
makes it, offline), discretised exactly for its rate:

.. math::

    x_e^+ = \\Phi x_e + G_y \\, \\omega_{meas}
            + G_w \\, [T_m, \\; F_R(\\hat v) - M \\rho g \\hat v]^T, \\qquad
    [\\hat v, \\hat\\omega] = C_e x_e, \\qquad \\hat v_r = R\\hat\\omega - \\hat v

Without a wheel-speed measurement it feeds back its own ``omega_hat``
(prediction on the model alone) and says so in its health.

Its vehicle speed follows the model: the slowest error mode of ``A_e``
decays at ``lambda`` = 0.02 /s for the bundled estimator, so the measured
wheel speed hardly corrects it and a mass or resistance the model does not
know makes it drift. Its standard deviation says so
(:class:`~railobs.observers.uncertainty.DriftBound` with that ``lambda``, on the
estimated acceleration), beside the wheel speed's own (the running RMS of the
innovation, over new samples only): the valid flag clears once the drift the model may have made is
beyond the limit, rather than publishing a confident wrong speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from railobs.arrays import FloatArray
from railobs.config import ConfigError, load_toml
from railobs.observers.base import Observer, ObserverSettings
from railobs.observers.uncertainty import DriftBound, Spread
from railobs.plants.base import Plant
from railobs.plants.locomotive import GRAVITY_MPS2, LocomotiveParams, LocomotivePlant
from railobs.synthesis import (
    Estimator,
    SynthesisError,
    UncertainModel,
    discretise,
    synthesise,
    uncertain_model,
    verify,
)

BUNDLED = Path(__file__).resolve().parent.parent / "params" / "robust_lmi.toml"


@dataclass(frozen=True)
class RobustLmiTuning:
    """Which synthesised estimator to run (``railobs synth robust-lmi`` writes one)."""

    estimator_file: str = str(BUNDLED)


@dataclass(frozen=True)
class SynthesisedFor:
    """The model an estimator file was synthesised for (its ``[synthesised_for]`` table)."""

    delta_max: float
    variable_bound: float
    a0: FloatArray
    a1: FloatArray
    b: FloatArray

    def fits(self, model: UncertainModel) -> bool:
        return all(
            mine.shape == theirs.shape and np.allclose(mine, theirs, rtol=1e-12, atol=0.0)
            for mine, theirs in ((self.a0, model.a0), (self.a1, model.a1), (self.b, model.b))
        )


def estimator_for(plant: LocomotiveParams, path: Path) -> tuple[Estimator, bool]:
    """The estimator in ``path`` if it was synthesised for what the observer is told of the
    plant (``plant``: a scenario's ``[observer.model]`` may tell another mass or load), else
    one synthesised anew for it with the file's ``delta`` range, ``rho`` and variable bound,
    and verified (:mod:`railobs.synthesis`, ~2 s); and whether it was synthesised anew. A file
    without ``[synthesised_for]`` is taken as it is."""
    estimator, made_for = load_estimator(path)
    if made_for is None:
        return estimator, False
    model = uncertain_model(
        plant, rolling_resistance=estimator.rolling_resistance, delta_max=made_for.delta_max
    )
    if made_for.fits(model):
        return estimator, False
    try:
        fresh = synthesise(model, variable_bound=made_for.variable_bound)
    except (SynthesisError, ImportError) as error:
        raise ConfigError(
            str(path), "synthesised_for", f"synthesised for another plant; anew: {error}"
        ) from None
    if not verify(model, fresh).passed:
        raise ConfigError(
            str(path), "synthesised_for", "synthesised anew for this plant, it fails its check"
        )
    return fresh, True


def load_estimator(path: Path) -> tuple[Estimator, SynthesisedFor | None]:
    """A synthesised estimator file and the model it was made for (None if it does not say);
    a missing or malformed one is a :class:`ConfigError`."""
    document = load_toml(path)
    try:
        table = document["estimator"]
        matrices = {k: np.array(table[k], dtype=float) for k in ("a_e", "b_ey", "b_ew", "c_e")}
        gamma = float(table["gamma"])
        rolling_resistance = float(table["rolling_resistance"])
    except (KeyError, TypeError, ValueError) as error:
        raise ConfigError(
            str(path), "estimator", f"not a synthesised estimator ({error})"
        ) from None
    shapes = {"a_e": (3, 3), "b_ey": (3, 1), "c_e": (2, 3)}
    if any(matrices[name].shape != shape for name, shape in shapes.items()):
        raise ConfigError(
            str(path), "estimator", "a_e, b_ey, c_e must be 3 x 3, 3 x 1, 2 x 3 (three states)"
        )
    if matrices["b_ew"].shape != (3, 2):
        raise ConfigError(str(path), "estimator", "b_ew must have two columns: torque, resistance")
    estimator = Estimator(gamma=gamma, rolling_resistance=rolling_resistance, **matrices)
    if "synthesised_for" not in document:
        return estimator, None
    try:
        table = document["synthesised_for"]
        made_for = SynthesisedFor(
            delta_max=float(table["delta_max"]),
            variable_bound=float(table["variable_bound"]),
            **{k: np.array(table[k], dtype=float) for k in ("a0", "a1", "b")},
        )
    except (KeyError, TypeError, ValueError) as error:
        raise ConfigError(str(path), "synthesised_for", f"malformed ({error})") from None
    return estimator, made_for


class RobustLmi(Observer):
    """The discretised robust estimator on plant C."""

    name = "robust-lmi"
    input_names = ("motor_torque_nm",)
    measurement_names = ("omega_wheel_radps",)
    estimate_names = (
        "omega_wheel_radps",
        "slip_velocity_mps",
        "vehicle_speed_mps",
        "reference_speed_mps",
    )
    snapshot_attributes = ("x_e", "_drift.bound", "_spread.mean_square", "_speed_before")

    def __init__(
        self,
        settings: ObserverSettings,
        estimator: Estimator,
        plant: LocomotiveParams,
        initial_speed_mps: float,
        *,
        synthesised_anew: bool = False,
    ) -> None:
        super().__init__(settings)
        self.synthesised_anew = synthesised_anew
        """Whether ``estimator`` was synthesised at build for a plant its file was not made for."""
        self._resistance = plant.resistance()
        self._linear_resistance_per_mps = (
            plant.mass_kg * estimator.rolling_resistance * GRAVITY_MPS2
        )
        phi, g_y, g_w = discretise(estimator, settings.period_s)
        # Three states and one output at a time: plain floats, several times cheaper than
        # NumPy's per-call overhead on arrays this small.
        self._phi = phi.tolist()
        self._g_y = g_y[:, 0].tolist()
        self._g_torque, self._g_resistance = g_w.T.tolist()
        self._speed_row, self._omega_row = estimator.c_e.tolist()
        self._radius = plant.wheel_radius_m
        self._c_e = estimator.c_e
        self.x_e: list[float] = self._rolling_without_slip(initial_speed_mps)
        self._omega_before = initial_speed_mps / plant.wheel_radius_m
        uncertainty = settings.uncertainty
        slowest_decay_per_s = -float(np.max(np.linalg.eigvals(estimator.a_e).real))
        self._drift = DriftBound(slowest_decay_per_s, uncertainty)
        self._spread = Spread(
            np.array([uncertainty.speed_std_floor_mps / plant.wheel_radius_m]),
            uncertainty.running_rms_time_s,
        )
        self._speed_before = initial_speed_mps

    def _rolling_without_slip(self, speed_mps: float) -> list[float]:
        """The least-norm ``x_e`` with ``C_e x_e = [v, v / R]``."""
        target = np.array([speed_mps, speed_mps / self._radius])
        return list(np.linalg.lstsq(self._c_e, target, rcond=None)[0].tolist())

    def _start_from(self, measurements: FloatArray, usable: np.ndarray) -> None:
        """After a restart only the wheel speed is known: start rolling without slip at it
        (the valid flag waits for ``settle_s``)."""
        if usable[0]:
            omega = float(measurements[0])
            self.x_e, self._omega_before = self._rolling_without_slip(omega * self._radius), omega
            self._speed_before = omega * self._radius

    def _predict(self, dt_s: float, inputs: FloatArray) -> None:
        """Advance as if the wheel speed were the estimator's own; ``_correct`` adds the rest."""
        x0, x1, x2 = self.x_e
        s0, s1, s2 = self._speed_row
        w0, w1, w2 = self._omega_row
        omega = self._omega_before = w0 * x0 + w1 * x1 + w2 * x2
        speed = s0 * x0 + s1 * x1 + s2 * x2
        resistance = self._resistance.force_n(speed) - self._linear_resistance_per_mps * speed
        torque = float(inputs[0])
        self._drift.update((speed - self._speed_before) / dt_s, dt_s)
        self._speed_before = speed
        (p00, p01, p02), (p10, p11, p12), (p20, p21, p22) = self._phi
        gy0, gy1, gy2 = self._g_y
        gt0, gt1, gt2 = self._g_torque
        gr0, gr1, gr2 = self._g_resistance
        self.x_e = [  # Phi x + G_y omega + G_w [T_m, F_R]: three rows written out
            p00 * x0 + p01 * x1 + p02 * x2 + gy0 * omega + gt0 * torque + gr0 * resistance,
            p10 * x0 + p11 * x1 + p12 * x2 + gy1 * omega + gt1 * torque + gr1 * resistance,
            p20 * x0 + p21 * x1 + p22 * x2 + gy2 * omega + gt2 * torque + gr2 * resistance,
        ]

    def _correct(self, measurements: FloatArray, usable: np.ndarray) -> tuple[FloatArray, float]:
        """The estimator is linear: the measured speed enters as its difference from the own."""
        innovation = float(measurements[0]) - self._omega_before
        (x0, x1, x2), (gy0, gy1, gy2) = self.x_e, self._g_y
        self.x_e = [x0 + gy0 * innovation, x1 + gy1 * innovation, x2 + gy2 * innovation]
        innovations = np.array([innovation])
        gap_s = self.sample_gap_s(0)  # NaN: a held sample, not another look at the encoder
        if not math.isnan(gap_s):
            self._spread.update(innovations, usable, gap_s)
        return innovations, float("nan")

    def _std(self) -> FloatArray:
        """``sigma_omega`` from the innovation; ``sigma_v^2 = (b/2)^2 + (R sigma_omega)^2``;
        the slip's adds the wheel's circumferential speed's again."""
        omega = math.sqrt(self._spread.mean_square[0])
        circumferential = self._radius * omega
        vehicle = math.hypot(self._drift.std, circumferential)
        return np.array([omega, math.hypot(vehicle, circumferential), vehicle, vehicle])

    def _estimates(self) -> FloatArray:
        x0, x1, x2 = self.x_e
        s0, s1, s2 = self._speed_row
        w0, w1, w2 = self._omega_row
        vehicle = s0 * x0 + s1 * x1 + s2 * x2
        omega = w0 * x0 + w1 * x1 + w2 * x2
        return np.array([omega, self._radius * omega - vehicle, vehicle, vehicle])


def build(
    settings: ObserverSettings,
    plant: Plant,
    tuning: RobustLmiTuning,
    initial_speed_mps: float,
    initial_mu0: float,
) -> RobustLmi:
    """The registry's constructor (see :mod:`railobs.observers`)."""
    del initial_mu0  # the estimator is robust to friction: it has no friction belief
    if not isinstance(plant, LocomotivePlant):
        raise TypeError("robust-lmi observes the locomotive (plant C) only")
    estimator, anew = estimator_for(plant.params, Path(tuning.estimator_file))
    return RobustLmi(settings, estimator, plant.params, initial_speed_mps, synthesised_anew=anew)
