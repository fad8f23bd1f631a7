"""Per-step cost of an FMU behind a port map (orchestrator/cosim/portmap.py), as ratios to the 0.5 ms budget.

Systems (the shipped `default` scenario, native catenary, 300 km/h, 0.5 ms):

- `ours`: our pantograph_lumped FMU;
- `their SI`: the third-party pythonfmu pantograph of tests/foreign_fmus.py (other names, SI
  units: the map renames only, so every loop takes the unconverted path);
- `their kN`: the same slave in kN, mm, mm/s, km/h with offset and sign (converted in every loop);
- `FMI 3.0 catenary`: the native catenary's FMI 3.0 build, renamed, with our pantograph (the loop
  calls its fmi3 functions by address).

The master, recording every port and a study's columns, runs every system `--repeat` times,
interleaved; the table gives the median us/step and its ratio to the 0.5 ms step. The
conversion's own cost is `their kN` minus `their SI`.

    python benchmarks/bench_portmap.py [--seconds 2] [--repeat 3]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from foreign_fmus import NOMINAL_MM, renamed_fmi3, their_pantograph  # noqa: E402

from orchestrator import scenario  # noqa: E402
from orchestrator.cosim import master, portmap  # noqa: E402
from orchestrator.run import ensure_fmus  # noqa: E402

MAP_KN = {"strip[1].force": "F_contact", "strip[1].z_wire": {"name": "wire_height", "offset": -NOMINAL_MM / 1000},
          "strip[1].vz_wire": {"name": "wire_sink_rate", "sign": -1}, "speed": "v_train", "step": "h_int",
          "extrapolate_wire": "extrapolate", "preset": "variant"}
MAP_SI = {**MAP_KN, "strip[1].z_wire": "wire_height", "strip[1].vz_wire": "wire_sink_rate"}
CAT_NAMES = {"contact[1].force": "Fc", "contact[1].z": "zc", "contact[1].vz": "vzc", "contact[1].x": "xc",
             "x_train": "s_train", "uplift_support": "uplift"}


def systems(seconds: float, work: Path) -> dict[str, scenario.Scenario]:
    from fmus.catenary_modal.native import build as nb

    def base():
        sc = scenario.load("default").with_changes(catenary="native")
        sc.duration_s, sc.x_end_m = float(seconds), None
        sc.analysis_from_m = sc.analysis_to_m = None
        return sc

    out = {"ours": base()}
    for label, units, ports in (("their SI", "si", MAP_SI), ("their kN", "kn", MAP_KN)):
        sc = base()
        sc.pantographs[0].fmu = str(their_pantograph(units))
        sc.pantographs[0].ports = portmap.parse(ports, "pantograph", "ports")
        out[label] = sc
    fmi3 = nb.build(work, "3s-75-115", platforms=("linux64",), fmi_version=3, use_system_compiler=True)
    sc = base()
    sc.catenary_fmu = str(renamed_fmi3(fmi3, CAT_NAMES, work / "their_catenary.fmu"))
    sc.catenary_ports = portmap.parse(CAT_NAMES, "catenary", "ports")
    out["FMI 3.0 catenary"] = sc
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    with tempfile.TemporaryDirectory(prefix="cathil-bench-portmap-") as d:
        scs = systems(args.seconds, Path(d))
        fmus = ensure_fmus(scs["ours"])
        times: dict[tuple[str, str], list[float]] = {}
        for _ in range(args.repeat):
            for label, sc in scs.items():
                for record in master.RECORDS:
                    rep = master.run(sc, fmus, out=Path(d) / "run", progress=False, overwrite=True, record=record)
                    times.setdefault((label, f"record {record}"), []).append(rep.wall_s / rep.steps)
    print(f"{'system':<20} {'loop':<16} {'us/step':>9} {'/ 0.5 ms':>9}")
    for (label, loop), ts in times.items():
        us = 1e6 * statistics.median(ts)
        print(f"{label:<20} {loop:<16} {us:9.1f} {us / 500.0:9.3f}")


if __name__ == "__main__":
    main()
