"""Static stiffness of the contact wire along a span with slackening droppers (paper sec. 4.1,
Figure 4), and the `catenary-hil stiffness` command.

For a static upward force F at line position x the window is placed as the model places it
(the force as leading contact point, parameters.window_start), and the static problem of the
linearised model with bilinear droppers is solved,
    (K_wire + K_supports) q = phi_c(x) F + sum_droppers Q_d(q),
where a taut dropper adds k_d b b^T to the stiffness (b = [-phi_c(s_d), phi_m(s_d)], the
elongation is b q) and a slack one applies the constant generalised force T0 b (its static
tension is released). The set of slack droppers is found by active-set iteration (solve, mark the
droppers with T0 + k_d b q < 0 as slack, repeat until the set no longer changes). The stiffness is
F / z_c(x), z_c the static uplift of the contact wire under the force.
"""

from __future__ import annotations

import numpy as np

from .assembly import StepData, assemble, dense_matrices, shapes
from .parameters import ModalParameters


class StaticSolver:
    """The static problem of one window: the linear matrices are assembled once."""

    def __init__(self, data: StepData):
        self.data = data
        _, self.K0, _ = dense_matrices(data, taut=False)
        self.B = np.hstack([-data.pd_c, data.pd_m])
        self._factors: dict[bytes, tuple] = {}  # Cholesky factor per slack set (few distinct sets)

    def _factor(self, slack: np.ndarray):
        from scipy.linalg import cho_factor

        key = np.packbits(slack).tobytes()
        if key not in self._factors:
            taut = ~slack
            K = self.K0 + self.B[taut].T @ (self.data.k_dropper[taut][:, None] * self.B[taut])
            self._factors[key] = cho_factor(K)
        return self._factors[key]

    def solve(self, s_force, force, max_iter: int = 100) -> tuple[np.ndarray, np.ndarray]:
        """(q, slack) for `force` (N, upward) at window coordinate s_force; either may be one value
        per contact point (their loads add)."""
        d, B = self.data, self.B
        s_force, force = np.broadcast_arrays(np.atleast_1d(np.asarray(s_force, dtype=float)),
                                             np.atleast_1d(np.asarray(force, dtype=float)))
        Q = np.zeros(d.n)
        Q[: d.nc] = force @ shapes(d.nc, s_force, d.window_length)
        slack = np.zeros(d.n_droppers, dtype=bool)
        from scipy.linalg import cho_solve

        for _ in range(max_iter):
            q = cho_solve(self._factor(slack), Q + B[slack].T @ d.t0[slack])
            new = d.t0 + d.k_dropper * (B @ q) < 0
            if np.array_equal(new, slack):
                return q, slack
            slack = new
        raise RuntimeError(f"slack-dropper set did not settle in {max_iter} iterations "
                           f"(force {force.tolist()} N at s = {s_force.tolist()} m)")


def static_solution(data: StepData, s_force: float, force: float, max_iter: int = 100) -> tuple[np.ndarray, np.ndarray]:
    """(q, slack) of the static problem for `force` (N, upward) at window coordinate s_force."""
    return StaticSolver(data).solve(s_force, force, max_iter)


def stiffness_profile(params: ModalParameters, force: float, x) -> dict[str, np.ndarray]:
    """Static stiffness (N/m), uplift (m) and slack droppers for `force` at each line position x."""
    if not (np.isfinite(force) and force > 0):
        raise ValueError(f"force = {force!r} N: the static contact force must be finite and positive")
    data = assemble(params)
    solver = StaticSolver(data)
    x = np.atleast_1d(np.asarray(x, dtype=float))
    k, z, n_slack, slack_x = np.empty(x.size), np.empty(x.size), np.empty(x.size, dtype=int), []
    for i, xi in enumerate(x):
        xw = params.window_start(xi)
        s = xi - xw
        q, slack = solver.solve(s, force)
        z[i] = shapes(data.nc, s, data.window_length)[0] @ q[: data.nc]
        k[i] = force / z[i]
        n_slack[i] = int(slack.sum())
        slack_x.append(data.dropper_s[slack] + xw)
    return {"x": x, "stiffness": k, "uplift": z, "n_slack": n_slack, "slack_x": slack_x}


def main(args) -> int:
    """`catenary-hil stiffness --catenary --preset --line --force --points --out`: CSV and PNG of one
    span (modal: the span two spans into the line, where the window places it; FE: a span in the
    middle of the tension section)."""
    import sys
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..common.line import LineError, load
    from .parameters import ModalParameterError

    model = getattr(args, "catenary", "modal")
    try:
        line = load(args.line)
        if args.points < 2:
            raise ValueError(f"--points = {args.points}: at least 2 points along the span are needed")
        L = line.span_length
        s = np.linspace(0.0, L, int(args.points))
        if model == "fe":
            from ..common.fe import static as fe_static
            x0 = fe_static.middle_span(line)
            k, slack_x = fe_static.stiffness(line, x0 + s, float(args.force), slack=True)
            res = {"stiffness": k, "n_slack": np.array([len(v) for v in slack_x])}
            res["uplift"] = float(args.force) / k
            label = "FE"
        else:
            params = ModalParameters.preset(args.preset, line=line)
            res = stiffness_profile(params, float(args.force), 2 * L + s)
            label = params.name
    except (ModalParameterError, LineError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"stiffness_{label}_{line.name}_{args.force:g}N"
    table = np.column_stack([s, res["stiffness"], res["uplift"], res["n_slack"]])
    np.savetxt(out / f"{stem}.csv", table, delimiter=",", fmt=["%.6f", "%.6f", "%.9e", "%d"],
               header="x_m,stiffness_N_per_m,uplift_m,n_slack", comments="")
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(s, res["stiffness"], label=f"{label}, {args.force:g} N")
    for xd in line.dropper_positions:
        ax.axvline(xd, color="0.85", lw=0.8, zorder=0)
    ax.set_xlabel("x in span (m)")
    ax.set_ylabel("stiffness (N/m)")
    ax.set_title(f"Static contact-wire stiffness, line {line.name} (droppers: grey lines)")
    ax.set_xlim(0, L)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / f"{stem}.png", dpi=120)
    plt.close(fig)
    print(f"stiffness {label} on {line.name}, {args.force:g} N: min {res['stiffness'].min():.0f} N/m, "
          f"max {res['stiffness'].max():.0f} N/m, up to {res['n_slack'].max()} slack droppers; "
          f"wrote {out / (stem + '.csv')} and {out / (stem + '.png')}")
    return 0
