"""Parameters of the virtual HIL test rig (paper section 2), with defaults and their sources.

The rig sits between the real-time catenary and a real pantograph: per collector strip one
vertical hydraulic actuator in stroke control with a load cell and a contact shoe on its rod, a
lateral slider that moves the contact point across the head (the stagger), and the real-time
board's A/D (load cells) and D/A (stroke commands) at `sample_rate`.

Defaults describe a plausible servo-hydraulic rig; the paper gives only the sampling frequency
(2 kHz), the number of actuators (two, one per strip), stroke control and a reaction frame stiff
up to 30 Hz. Everything else is an assumption, stated where it is set (DEFAULT_SOURCES).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

from ..common.ports import MAX_STRIPS


MAX_SAMPLE_RATE = 100e3  # Hz
MAX_DELAY = 0.05  # s
MAX_DELAY_LINE = 100_000  # servo steps held per actuator
MAX_WINDOW = 10.0  # s
MAX_IDENTIFY_TIME = 60.0  # s
MAX_IDENTIFY_SAMPLES = 400_000
IDENTIFY_PERIOD_HZ = 1.0  # the multisine's period is 1 / this: its frequency lines lie on this grid


class RigParameterError(ValueError):
    """A rig parameter that breaks a rule; the message names parameter, value and rule."""


DEFAULT_SOURCES = {
    "sample_rate": "2 kHz A/D and D/A of the paper's dSpace DS1006 board (section 2)",
    "actuator_frequency": "assumption: closed-loop natural frequency 80 Hz of a servo-hydraulic actuator in stroke "
                          "control at small amplitude (such actuators reach -3 dB at 50-150 Hz); the paper's rig "
                          "works in 0-20 Hz",
    "actuator_damping": "assumption: 0.7, a servo loop tuned for flat gain",
    "transport_delay": "assumption: 0.5 ms, servo valve and controller latency",
    "stroke_limit": "assumption: +-0.2 m, twice the largest contact wire uplift of a high-speed line",
    "velocity_limit": "assumption: 1 m/s, valve flow limit; the contact wire moves at most about 0.5 m/s",
    "shoe_mass": "assumption: 1.5 kg of shoe and load cell flange between the cell and the contact",
    "load_cell_stiffness": "assumption: 2e7 N/m, a stiff strain-gauge cell (resonance with the shoe 580 Hz)",
    "force_full_scale": "assumption: +-5000 N load cell range: it must hold the shoe's inertia transients under the "
                        "compensated command (1.2-1.4 kN peaks at the dropper kinks of the catenary models' static "
                        "profile at 300 km/h, more with longer delays), not only the contact force",
    "force_bits": "16 bit A/D (DS1006 class boards)",
    "stroke_full_scale": "assumption: +-0.25 m D/A range of the stroke command",
    "stroke_bits": "16 bit D/A",
    "force_limit": "assumption: 4000 N, the load cell's overload watch at 80 % of its +-5 kN range (the cell also "
                   "carries the shoe's inertia, 1.2-2.2 kN under the compensated command)",
    "velocity_trip": "rod speed watch below the valve's limit (default: none; the saturation watch holds)",
    "saturation_time": "assumption: 10 ms at the valve's velocity limit stops the test (the rod no longer follows "
                       "its command; at the static profile's kinks it saturates for 1-2 ms)",
    "tracking_limit": "assumption: 20 mm between the measured stroke and the stroke the nominal servo model gives "
                      "for the same commands (a few mm at the dropper kinks)",
    "inverse_rolloff": "assumption: the actuator inverse rolled off by a bilinear second-order low-pass (damping 0.7) "
                       "at 8 times the nominal servo frequency with the inertia compensation (at most 0.4 times the "
                       "sample rate), at most at the servo frequency without it (model.rolloff_frequency)",
    "stability_stop": "the safety chain also stops a loop the stability observer finds running away",
    "observer_window": "assumption: 0.2 s windows of the stability observer (several periods of the 5-30 Hz contact "
                       "modes)",
    "identify_amplitude": "assumption: 2 mm peak stroke of the identification's multisine",
    "identify_time": "assumption: 3 s of identification: one settling period and two measured periods of 1 s",
    "ramp_time": "assumption: 0.5 s smooth ramp-in of the stroke command from the static state",
    "contact_stiffness": "50 000 N/m, the penalty contact of EN 50318 (the pantograph's contact_stiffness): the law "
                         "that splits the measured force over two wires and shapes the shoe where the strip presses "
                         "on both",
    "stagger_amplitude": "0.2 m, the usual zig-zag of a high-speed line (paper: triangular wave over two spans)",
}


@dataclass(frozen=True)
class RigParameters:
    """The rig. SI units; frequencies in Hz.

    sample_rate: Hz, A/D and D/A rate of the real-time board; the communication step must be a
        whole number of samples.
    servo_substeps: internal steps of the actuator model per sample (its transport delay must be a
        whole number of them).
    computation_delay: samples from the end of the A/D's sample to the end of the catenary step that
        uses it (1: the board computes within one sample; the minimum).
    actuator_frequency, actuator_damping: closed-loop natural frequency (Hz) and damping ratio of
        each actuator in stroke control; transport_delay (s) before it.
    stroke_limit (m): a stroke beyond it stops the test; velocity_limit (m/s): the actuator's rod
        speed saturates there.
    shoe_mass (kg): mass between the load cell and the contact; load_cell_stiffness (N/m).
    force_full_scale (N), force_bits; stroke_full_scale (m), stroke_bits: converter ranges (+- full
        scale) and resolution; bits = 0 turns quantisation off.
    force_noise (N r.m.s., Gaussian, seeded by noise_seed) added before the A/D.
    Safety chain, on the rig's own sensors: stroke_limit (m), the rod speed (saturated at
        velocity_limit for longer than saturation_time (s), or beyond velocity_trip (m/s) if set),
        force_limit (N, the load cell), tracking_limit (m, the measured stroke against the stroke the
        nominal servo model gives for the same commands), and with stability_stop the stability
        observer (a loop that runs away: model.StabilityObserver) over windows of observer_window (s).
    start_force (N per strip): the force each cell carries at rest, so that the catenary's first step
        is loaded (None: the `contact[s].force` input at initialisation).
    ramp_time (s): the stroke command blends from the static state to the catenary's over this time.
    stagger_amplitude (m), span_length (m), stagger_x0 (m, a support where the wire is at
        +amplitude): the slider's triangular wave over two spans.
    predictor, inverse, inertia_compensation: the board's compensation (each switchable); the
        inertia compensation takes the shoe's acceleration from an accelerometer on the shoe (as
        line measurements do, EN 50317), or with inertia_from_model from the nominal actuator model
        driven by the same commands (velocity limit included);
    inverse_rolloff: the actuator inverse's correction passes a second-order low-pass (damping 0.7)
        at inverse_rolloff times the nominal frequency, at most 1 times without the inertia
        compensation (model.rolloff_frequency; 0: none);
    nominal_*: the actuator and shoe model the compensation uses (defaults: the actual ones).
    contact_stiffness (N/m): the penalty law of the strip on a contact wire, force k (z_strip -
        z_wire) where positive, as the pantograph's (its contact_stiffness): where the strip reaches
        two wires (an overlap) the shoe follows the surface that law makes of them and the measured
        force is split over them by it (model.two_wire_surface, model.split_force).
    identify: before the test the rig drives each actuator with a multisine (identify_amplitude peak
        stroke, within the velocity limit, over identify_time), fits the servo's frequency, damping
        and delay from the measured stroke (model.identify_servo) and gives the compensation those.
    """

    n_strips: int = 1
    sample_rate: float = 2000.0
    servo_substeps: int = 4
    computation_delay: int = 1
    actuator_frequency: float = 80.0
    actuator_damping: float = 0.7
    transport_delay: float = 0.5e-3
    stroke_limit: float = 0.2
    velocity_limit: float = 1.0
    shoe_mass: float = 1.5
    load_cell_stiffness: float = 2.0e7
    force_full_scale: float = 5000.0
    force_bits: int = 16
    stroke_full_scale: float = 0.25
    stroke_bits: int = 16
    force_noise: float = 0.0
    noise_seed: int = 1
    force_limit: float = 4000.0
    velocity_trip: float | None = None
    saturation_time: float = 0.01
    tracking_limit: float = 0.02
    stability_stop: bool = True
    observer_window: float = 0.2
    start_force: float | None = None
    ramp_time: float = 0.5
    stagger_amplitude: float = 0.2
    span_length: float = 57.0
    stagger_x0: float = 0.0
    predictor: bool = False
    inverse: bool = False
    inertia_compensation: bool = False
    inertia_from_model: bool = False
    inverse_rolloff: float = 8.0
    identify: bool = False
    identify_amplitude: float = 0.002
    identify_time: float = 3.0
    nominal_frequency: float | None = None
    nominal_damping: float | None = None
    nominal_delay: float | None = None
    nominal_shoe_mass: float | None = None
    contact_stiffness: float = 50000.0

    def __post_init__(self):
        self.validate()

    # ---- derived -------------------------------------------------------------------------
    @property
    def sample_period(self) -> float:
        return 1.0 / self.sample_rate

    @property
    def servo_step(self) -> float:
        return self.sample_period / self.servo_substeps

    @property
    def delay_substeps(self) -> int:
        return int(round(self.transport_delay / self.servo_step))

    def nominal(self, name: str) -> float:
        """The compensation's model value of `frequency`, `damping`, `delay` or `shoe_mass`."""
        v = getattr(self, f"nominal_{name}")
        if v is not None:
            return float(v)
        return float({"frequency": self.actuator_frequency, "damping": self.actuator_damping,
                      "delay": self.transport_delay, "shoe_mass": self.shoe_mass}[name])

    def loop_delay(self) -> float:
        """Delay the rig adds to the loop against the ideal coupling, by the nominal model (s).

        In the co-simulation (Gauss-Seidel, catenary, rig, pantograph) the ideal pantograph holds
        the wire the catenary gives for the step's end; with the rig, the D/A holds that same value
        (the same hold, so no extra lag) and the pantograph then holds the shoe's end-of-step
        position, half a sample ahead of the shoe's mean over the step. The force path adds
        `computation_delay` samples. So: d T + tau_nom - T / 2 (plus the servo's own lag, which the
        inverse takes out)."""
        T = self.sample_period
        return self.computation_delay * T + self.nominal("delay") - 0.5 * T

    def with_overrides(self, **values) -> "RigParameters":
        known = {f.name for f in fields(self)}
        bad = sorted(set(values) - known)
        if bad:
            raise RigParameterError(f"rig: unknown parameter(s) {bad}; known: {sorted(known)}")
        return replace(self, **values)

    # ---- rules ---------------------------------------------------------------------------
    def validate(self) -> None:
        def bad(name, rule):
            raise RigParameterError(f"rig: {name} = {getattr(self, name)!r} {rule}")

        def positive(name):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                bad(name, "must be a finite positive number")

        def non_negative(name):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                bad(name, "must be finite and >= 0")

        def whole(name, lo, hi=None):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v < lo or (hi is not None and v > hi):
                bad(name, f"must be a whole number in {lo}..{hi if hi is not None else 'inf'}")

        whole("n_strips", 1, MAX_STRIPS)
        for n in ("sample_rate", "actuator_frequency", "actuator_damping", "stroke_limit", "velocity_limit",
                  "load_cell_stiffness", "force_full_scale", "stroke_full_scale", "force_limit", "span_length",
                  "tracking_limit", "observer_window", "contact_stiffness", "identify_amplitude", "identify_time", "saturation_time"):
            positive(n)
        for n in ("transport_delay", "shoe_mass", "force_noise", "ramp_time", "stagger_amplitude", "inverse_rolloff"):
            non_negative(n)
        if self.velocity_trip is not None:
            positive("velocity_trip")
        if self.start_force is not None:
            v = self.start_force
            if not (isinstance(v, (int, float)) and math.isfinite(v) and abs(v) <= self.force_full_scale):
                bad("start_force", f"must be finite and within the load cell's range +-{self.force_full_scale:g} N")
        # the delay lines and the identification's records are sized from these: bounded before allocation
        for name, hi, why in (("sample_rate", MAX_SAMPLE_RATE, "a real-time board's rate"),
                              ("transport_delay", MAX_DELAY, "a servo valve's latency"),
                              ("observer_window", MAX_WINDOW, "several periods of the contact modes"),
                              ("identify_time", MAX_IDENTIFY_TIME, "an identification run"),
                              ("ramp_time", MAX_WINDOW, "a ramp-in")):
            if getattr(self, name) > hi:
                bad(name, f"must be at most {hi:g} ({why})")
        if not math.isfinite(self.stagger_x0):
            bad("stagger_x0", "must be finite")
        whole("servo_substeps", 1, 1000)
        whole("computation_delay", 1, 100)
        whole("force_bits", 0, 32)
        whole("stroke_bits", 0, 32)
        whole("noise_seed", 0)
        d = self.transport_delay / self.servo_step
        if abs(d - round(d)) > 1e-6:
            bad("transport_delay", f"must be a whole number of servo steps (sample period / servo_substeps = "
                                   f"{self.servo_step:.6g} s); change servo_substeps or the delay")
        if self.servo_substeps * self.transport_delay * self.sample_rate > MAX_DELAY_LINE:
            bad("transport_delay", f"needs a delay line of {self.delay_substeps + 1} servo steps, more than "
                                   f"{MAX_DELAY_LINE}; lower servo_substeps, sample_rate or the delay")
        if self.identify_time * self.sample_rate > MAX_IDENTIFY_SAMPLES:
            bad("identify_time", f"is {self.identify_time * self.sample_rate:.6g} samples at sample_rate "
                                 f"{self.sample_rate:g} Hz, more than {MAX_IDENTIFY_SAMPLES}")
        if self.identify_time < 3.0 / IDENTIFY_PERIOD_HZ:
            bad("identify_time", f"must hold one settling and two measured periods of the multisine "
                                 f"({3.0 / IDENTIFY_PERIOD_HZ:g} s)")
        if self.stroke_full_scale < self.stroke_limit:
            bad("stroke_full_scale", f"must cover the stroke limit {self.stroke_limit} m")
        for name, rule in (("nominal_frequency", "positive"), ("nominal_damping", "positive"),
                           ("nominal_delay", "non_negative"), ("nominal_shoe_mass", "non_negative")):
            if getattr(self, name) is not None:
                positive(name) if rule == "positive" else non_negative(name)
        for n in ("predictor", "inverse", "inertia_compensation", "inertia_from_model", "stability_stop", "identify"):
            if not isinstance(getattr(self, n), bool):
                bad(n, "must be true or false")
