"""`roadpipe fleet simulate`: write the simulated example fleet (roadpipe.fleet.fleet_example).

The application side of the example: it knows the survey examples' true vehicles (the car of
config/survey.yaml, the bus of config/survey.yaml overlaid by config/survey_bus.yaml, the
truck of config/survey_truck.yaml; each differs from its models' calibrated vehicle as in its
survey example) and hands their parameter sheets to
:func:`roadpipe.fleet.fleet_example.write_fleet`, which sits below this layer. The van (the
uncalibrated vehicle of the bad inputs) is the car's data sheet off by 10 % (seed 9900).

    roadpipe fleet simulate OUT [--days N] [--passes-per-day N] [--start-date YYYY-MM-DD]
                                [--seed N] [--only-days D1,D2] [--format nc|csv]
                                [--no-bad-inputs] [--jobs N]
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import yaml

from roadpipe.applications import survey_example
from roadpipe.fleet import fleet_example
from roadpipe.physics import vehicle

#: The project's root (config/ is there).
ROOT = Path(__file__).resolve().parents[3]


def overlay(base: dict, over: dict) -> dict:
    """``over`` merged into ``base`` as the survey workflow merges its --configfile overlays:
    mappings key by key, anything else replaced, ``None`` removing the key."""
    out = dict(base)
    for k, v in over.items():
        if v is None:
            out.pop(k, None)
        elif isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = overlay(out[k], v)
        else:
            out[k] = v
    return out


def _config(*names: str) -> dict:
    cfg: dict = {}
    for name in names:
        with open(ROOT / "config" / name, encoding="utf-8") as fh:
            cfg = overlay(cfg, yaml.safe_load(fh))
    return cfg


def true_vehicles() -> dict:
    """{sheet key: parameters} of the fleet's true vehicles: "car", "bus", "truck" (the survey
    examples' true vehicles, :func:`roadpipe.applications.survey_example.true_vehicle`) and
    "van" (the car's data sheet x U(0.9, 1.1), seed 9900)."""
    car_cfg = _config("survey.yaml")
    return {"car": survey_example.true_vehicle(car_cfg),
            "bus": survey_example.true_vehicle(_config("survey.yaml", "survey_bus.yaml")),
            "truck": survey_example.true_vehicle(_config("survey.yaml", "survey_truck.yaml")),
            "van": vehicle.nominal_parameters(vehicle.load_parameters(car_cfg["vehicle"]),
                                              uncertainty=0.10, seed=9900)}


def parser() -> argparse.ArgumentParser:
    """The command's options."""
    p = argparse.ArgumentParser(
        prog="roadpipe fleet simulate",
        description="Write a simulated fleet: OUT/network.geojson, OUT/vehicles.yaml, "
                    "OUT/drives/<date>/<vehicle>/<pass>.nc and OUT/truth/ (the spec, the "
                    "planted changes, the bad inputs, one row per pass). Re-running with the "
                    "same options rewrites the same bytes; --only-days writes some days alone.")
    p.add_argument("out", help="output directory")
    p.add_argument("--days", type=int, default=3, help="days in the period (default 3)")
    p.add_argument("--passes-per-day", type=int, default=20, help="passes a day (default 20)")
    p.add_argument("--start-date", default=fleet_example.FleetSpec.start_date,
                   help="first day, YYYY-MM-DD (default %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="the passes' and the plan's seed")
    p.add_argument("--only-days", default=None,
                   help="comma-separated day indices (0-based) or dates to write, e.g. 0,2 or "
                        "2027-01-05; default all")
    p.add_argument("--format", choices=fleet_example.FORMATS, default="nc",
                   help="logger file format (default nc)")
    p.add_argument("--no-bad-inputs", action="store_true", help="leave the bad inputs out")
    p.add_argument("--jobs", type=int, default=2, help="processes (default 2)")
    return p


def _days(text: str | None, spec: fleet_example.FleetSpec) -> list[int] | None:
    """Day indices from "0,2" or "2027-01-05,2027-01-07" (None: all)."""
    if not text:
        return None
    out = []
    for item in text.split(","):
        item = item.strip()
        if "-" in item:
            out.append((fleet_example.dt.date.fromisoformat(item)
                        - fleet_example.dt.date.fromisoformat(spec.start_date)).days)
        else:
            out.append(int(item))
    return out


def main(argv=None) -> int:
    """Parse ``argv`` (default sys.argv[1:]: the options after ``roadpipe fleet simulate``),
    write the fleet; 0 on success, 2 on bad input (one line on stderr)."""
    from tqdm import tqdm   # noqa: PLC0415

    from roadpipe.io import InputError   # noqa: PLC0415

    args = parser().parse_args(argv)
    spec = replace(fleet_example.FleetSpec(), days=args.days, passes_per_day=args.passes_per_day,
                   start_date=args.start_date, seed=args.seed, file_format=args.format,
                   bad_inputs=not args.no_bad_inputs)
    try:
        days = _days(args.only_days, spec)
        n_days = spec.days if days is None else len(set(days))
        total = sum(len([p for p in fleet_example.day_plan(spec, d) if not p.copy_of])
                    for d in (range(spec.days) if days is None else sorted(set(days))))
        with tqdm(total=total, unit="pass", file=sys.stderr,
                  desc=f"fleet {n_days} day(s)") as bar:
            fleet_example.write_fleet(spec, args.out, true_vehicles(), days=days,
                                      jobs=args.jobs, progress=bar.update)
    except InputError as exc:
        print(f"roadpipe fleet simulate: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
