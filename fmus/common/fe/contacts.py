"""The contact points' inputs and outputs, shared by the FE catenaries (FECatenary, FEWindowCatenary).

`checked_speed` and `read_forces` check a step's inputs; `ContactOutputs` is a mixin giving a model
that has `x_train`, `offsets`, `n_contacts`, `seg` (the dropper law segment of each dropper, -1:
slack), `_out_names` (the contact ports' names) and `contact_state()` / `nearest_support(x)` its
contact positions and the output values by port name (fmus/common/ports.py).
"""

from __future__ import annotations

import math

import numpy as np

from ..ports import MAX_CONTACTS, contact


def checked_contact_points(n_contacts, offsets, x_start: float, error: type[Exception]) -> tuple[int, np.ndarray]:
    """(n_contacts, offsets as an array) of a catenary's active contact points: a whole number in
    1..MAX_CONTACTS, one finite offset (m) each (all 0 when None), and a finite x_start; `error`
    naming the value and the rule otherwise."""
    if isinstance(n_contacts, bool) or int(n_contacts) != n_contacts or not 1 <= n_contacts <= MAX_CONTACTS:
        raise error(f"n_contacts = {n_contacts!r} must be a whole number in 1..{MAX_CONTACTS}")
    n = int(n_contacts)
    offsets = np.zeros(n) if offsets is None else np.asarray(offsets, dtype=float).ravel()
    if offsets.size != n or not np.all(np.isfinite(offsets)):
        raise error(f"offsets = {offsets.tolist()} must be {n} finite numbers (m), one per active contact point")
    if not np.isfinite(x_start):
        raise error(f"x_start = {x_start!r} m must be finite")
    return n, offsets


def checked_speed(speed, wave_speed: float, line_name: str, error: type[Exception], forward_only: str = "") -> float:
    """`speed` as a float, or `error` naming it: finite, below the contact wire's wave speed in size and,
    when `forward_only` (the reason) is given, >= 0."""
    speed = float(speed)
    if not math.isfinite(speed) or (forward_only and speed < 0.0):
        raise error(f"speed = {speed!r} m/s must be finite" + (f" and >= 0: {forward_only}" if forward_only else ""))
    c = wave_speed
    if abs(speed) >= c:
        raise error(f"speed = {speed:.3f} m/s ({speed * 3.6:.1f} km/h) must stay below the contact wire's "
                    f"wave speed sqrt(T / rho A) = {c:.3f} m/s ({c * 3.6:.1f} km/h) of line {line_name!r}")
    return speed


def read_forces(forces, out: np.ndarray, error: type[Exception]) -> None:
    """Write the contact forces (N, one per active contact point, finite) into `out`, or raise `error`."""
    n = out.size
    if len(forces) != n:
        raise error(f"forces has {len(forces)} values; {n} active contact points need one each")
    for k in range(n):
        fk = float(forces[k])
        if not math.isfinite(fk):
            raise error(f"{contact(k + 1, 'force')} = {fk!r} N must be finite")
        out[k] = fk


class ContactOutputs:
    """Mixin of the FE catenaries: contact positions, slack droppers and the output values."""

    @property
    def x_contacts(self) -> np.ndarray:
        return self.x_train + self.offsets

    @property
    def slack(self) -> np.ndarray:
        """Which droppers (of the model's stretch) are slack (a copy)."""
        return self.seg < 0

    @property
    def n_slack(self) -> int:
        return int(np.count_nonzero(self.seg < 0))

    def outputs(self) -> dict:
        """Output values by port name (fmus/common/ports.py); inactive contact points read 0."""
        xc, z, vz = self.contact_state()
        out = {"x_train": float(self.x_train)}
        names = self._out_names
        for k in range(MAX_CONTACTS):
            nx, nz, nv = names[k]
            if k < self.n_contacts:
                out[nx], out[nz], out[nv] = float(xc[k]), float(z[k]), float(vz[k])
            else:
                out[nx] = out[nz] = out[nv] = 0.0
        xs, up = self.nearest_support(float(xc[0]))
        out["x_support"] = xs
        out["uplift_support"] = up
        out["n_slack"] = self.n_slack
        return out
