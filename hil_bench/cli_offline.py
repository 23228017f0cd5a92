"""Sub-commands of the offline design tools: model-report, simulate, study, tune, compare, export-fmu."""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["add_offline_commands", "add_ship_option"]

_MANOEUVRES = ("slam-start", "crash-stop")  # offline.manoeuvres.MANOEUVRES, named here to keep --help light


def _model_report(args: argparse.Namespace) -> int:
    from offline.model_report import main as model_report_main

    return model_report_main(ship=args.ship, out=args.out)


def _simulate(args: argparse.Namespace) -> int:
    from offline.simulate import main as simulate_main

    return simulate_main(
        manoeuvre_kind=args.manoeuvre,
        out=args.out,
        logic=args.logic,
        settings=args.set,
        duration_s=args.duration,
        from_lever_pct=args.from_lever,
        ship=args.ship,
        fmu=args.fmu,
        fmu_map=args.map,
    )


def _export_fmu(args: argparse.Namespace) -> int:
    from client_plant.fmu_export import export_fmu

    written = export_fmu(args.ship, args.out)
    print(f"hil-bench export-fmu: wrote {written} (FMI 2.0 co-simulation; inputs the commands, outputs the field tags)")
    print(f"  and {written.with_suffix('.map.toml')}: hil-bench up --fmu {written} --map {written.with_suffix('.map.toml')}")
    return 0


def add_ship_option(p: argparse.ArgumentParser) -> None:
    """The --ship option shared by every command that reads a ship file."""
    p.add_argument(
        "--ship",
        type=Path,
        default=None,
        metavar="SHIP",
        help="a ship file (TOML), or an installed ship by name (hil-bench ships lists them); default: frigate",
    )


def _ships(_args: argparse.Namespace) -> int:
    from ships import installed_ships

    ships = installed_ships()
    width = max(len(ship.name) for ship in ships)
    for ship in ships:
        base = f" (on {ship.base})" if ship.base else ""
        print(f"{ship.name:<{width}}  {ship.title}{base}  {ship.path}")
    print("use one with --ship NAME, or a ship file of your own with --ship PATH")
    return 0


def _add_simulate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="one offline run of a slam start or a crash stop: time series, KPIs, figures",
        description="Run one emergency manoeuvre offline (controller and plant in one process, faster than "
        "real time) from steady running, and write timeseries.csv, kpi.json and PNG figures to --out.",
    )
    p.add_argument("manoeuvre", choices=_MANOEUVRES, help="slam-start: lever to +100 %%; crash-stop: lever to -100 %%")
    p.add_argument(
        "--logic", choices=("standard", "adaptive"), default=None,
        help="control logic (default: the ship file's automation.adaptive)",
    )
    p.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE",
        help="set an automation tuning parameter by its dotted name, e.g. slam_start.delta_rpm=5 "
        "(an 'automation.' prefix is accepted; repeatable)",
    )
    p.add_argument(
        "--duration", type=float, default=None, metavar="S",
        help="longest simulated time (s); default 900 for a slam start, 600 for a crash stop",
    )
    p.add_argument(
        "--from", dest="from_lever", type=float, default=None, metavar="LEVER",
        help="starting lever (%%), held in steady state before t = 0; default 0 (slam start), +100 (crash stop)",
    )
    add_ship_option(p)
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument(
        "--fmu", type=Path, default=None, metavar="MODEL.fmu",
        help="a co-simulation FMU as the plant (with --map), from its own start state: the lever at --from for 10 s, "
        "then the order; timeseries.csv only (default duration 70 s)",
    )
    p.add_argument("--map", type=Path, default=None, metavar="MAP.toml", help="with --fmu: the FMU's map to the bench's tags")
    p.set_defaults(handler=_simulate)


def _study(args: argparse.Namespace) -> int:
    from offline.study_command import main as study_main

    return study_main(
        manoeuvre_kind=args.manoeuvre,
        out=args.out,
        values=args.values,
        monte_carlo=args.monte_carlo,
        seed=args.seed,
        duration_s=args.duration,
        ship=args.ship,
        cluster=args.cluster,
        chunk_variants=args.chunk,
    )


def _tune(args: argparse.Namespace) -> int:
    from offline.tune import main as tune_main

    return tune_main(
        manoeuvre_kind=args.manoeuvre,
        out=args.out,
        rounds=args.rounds,
        monte_carlo=args.monte_carlo,
        seed=args.seed,
        duration_s=args.duration,
        ship=args.ship,
        values=args.values,
        cluster=args.cluster,
        chunk_variants=args.chunk,
    )


# Defaults of offline.study and offline.robustness, named here to keep --help light (a test pins them).
_STUDY_VALUES = {"slam-start": "0.5,0.75,1,1.5 (delta_rpm, rpm)", "crash-stop": "105,110,115,120,125 (n_th, rpm)"}
_DEFAULT_SEED = 2017
_DEFAULT_CHUNK_VARIANTS = 64  # offline.cluster.DEFAULT_CHUNK_VARIANTS


def _add_sweep_options(p: argparse.ArgumentParser) -> None:
    """Options shared by study and tune: Monte Carlo, seed, duration, ship."""
    p.add_argument(
        "--monte-carlo", type=int, default=0, metavar="N",
        help="also run on N sampled ships (hull fouling, displacement, engine health) and report KPI percentiles",
    )
    p.add_argument("--seed", type=int, default=_DEFAULT_SEED, help=f"seed of the sampled ships (default {_DEFAULT_SEED})")
    p.add_argument(
        "--duration", type=float, default=None, metavar="S", help="longest simulated time of each run (s); default 300 for a slam start, 600 for a crash stop",
    )
    add_ship_option(p)
    p.add_argument(
        "--cluster", default=None, metavar="ADDRESS",
        help="run the batches on a Dask cluster: a scheduler tcp://HOST:8786, or local:N for N worker processes here "
        "(default: in this process)",
    )
    p.add_argument(
        "--chunk", type=int, default=None, metavar="N",
        help=f"with --cluster, at most N variants per chunk (default {_DEFAULT_CHUNK_VARIANTS})",
    )


def _add_study(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "study",
        help="the paper's sensitivity study: standard scheme and adaptive logic at several delta_rpm or n_th",
        description="Run the standard scheme and the adaptive logic at several values of its tuning parameter "
        "(delta_rpm for slam-start, n_th for crash-stop) in one offline batch, and write kpis.csv, the paper's "
        "figures and report.md to --out.",
    )
    p.add_argument("manoeuvre", choices=_MANOEUVRES, help="slam-start sweeps delta_rpm, crash-stop sweeps n_th")
    p.add_argument(
        "--values", default=None, metavar="A,B,C",
        help="values of the swept parameter (rpm); default "
        + "; ".join(f"{k}: {v}" for k, v in _STUDY_VALUES.items()),
    )
    _add_sweep_options(p)
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.set_defaults(handler=_study)


def _add_tune(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "tune",
        help="search delta_rpm (fastest slam start) or n_th (shortest crash stop) within the design limits",
        description="Search the adaptive logic's tuning parameter for the best objective (time to 95 %% speed, "
        "head reach) with engine torque at most 100 %% of QE_lim, thrust at most the thrust-bearing limit and no "
        "governor saturation: a bracketing search, one batch of candidates per round.",
    )
    p.add_argument("manoeuvre", choices=_MANOEUVRES, help="slam-start tunes delta_rpm, crash-stop tunes n_th")
    p.add_argument("--rounds", type=int, default=2, help="search rounds, the first grid included (default 2)")
    p.add_argument("--values", default=None, metavar="A,B,C", help="first-round grid (rpm); default the study's own")
    _add_sweep_options(p)
    p.add_argument("--out", type=Path, default=None, help="output directory for tune.json and tune.png (optional)")
    p.set_defaults(handler=_tune)


def _compare(args: argparse.Namespace) -> int:
    from offline.compare_command import main as compare_main

    return compare_main(log=args.log, out=args.out, ship=args.ship, max_shift_s=args.max_shift)


_DEFAULT_MAX_SHIFT_S = 2.0  # offline.compare.DEFAULT_MAX_SHIFT_S, named here to keep --help light (a test pins it)


def _add_compare(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare",
        help="the validation overlay: a HIL run's tag log against the offline run of the same bridge orders",
        description="Read a tag log of a HIL run (hil-bench up, or hil-bench log), replay its bridge orders (op/*, "
        "each from the plant step the bench's controller first acted on it) offline on the same ship file, and "
        "write the overlay of engine signal, pitch, engine speed, engine torque, thrust and ship speed, the "
        "differences (rms, max, time shift) and their causes (cycle timing, latency, residual) to --out: "
        "compare.json, report.md, overlay.png, differences.png.",
    )
    p.add_argument("log", type=Path, metavar="LOG", help="the tag log CSV (the first part if rotated)")
    add_ship_option(p)
    p.add_argument(
        "--max-shift", type=float, default=_DEFAULT_MAX_SHIFT_S, metavar="S",
        help=f"largest time shift searched either way (s; default {_DEFAULT_MAX_SHIFT_S:g})",
    )
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.set_defaults(handler=_compare)


def add_offline_commands(sub: argparse._SubParsersAction) -> None:
    """Register the offline commands on the top-level sub-parser."""
    p = sub.add_parser("model-report", help="the plant's characteristic curves and steady states")
    add_ship_option(p)
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.set_defaults(handler=_model_report)
    p = sub.add_parser("ships", help="the ships installed with the bench: what --ship NAME takes")
    p.set_defaults(handler=_ships)
    _add_simulate(sub)
    _add_study(sub)
    _add_tune(sub)
    _add_compare(sub)
    p = sub.add_parser(
        "export-fmu",
        help="the built-in plant of a ship file as an FMI 2.0 co-simulation FMU (pythonfmu), for other tools",
        description="Package the ship's plant as an FMU: inputs the commands (engine signal and pitch command "
        "in %%, helm order in deg), outputs the field tags in their units, the main ship parameters as FMU parameters.",
    )
    add_ship_option(p)
    p.add_argument("--out", type=Path, required=True, metavar="FILE.fmu", help="the FMU to write")
    p.set_defaults(handler=_export_fmu)
