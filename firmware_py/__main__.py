"""firmware-py command line."""
from __future__ import annotations

import argparse
import sys

from drivers.config import cli_number, override_arg
from drivers.config import parse_overrides as _overrides
from drivers.config_check import is_aerial


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="firmware-py", description="HIL controller service")
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run the control loop: the excavator over CAN, or with an aerial config "
                                   "the vehicles over MAVLink")
    r.add_argument("--config", default="config/excavator.yaml")
    r.add_argument("--dbc", default=None, help="DBC file (default: excavator.dbc beside the config)")
    r.add_argument("--set", type=override_arg, action="append", metavar="KEY=VALUE", help="override a config key, e.g. bus.channel=vcan0")
    r.add_argument("--law", choices=("ntsm", "pid"), default=None, help="aerial configs: the position law (default ntsm)")
    r.add_argument("--no-dcc", action="store_true", help="aerial configs: switch the deviation coupling off")
    r.add_argument("--duration", type=cli_number("seconds", 0.0), default=None,
                   help="aerial configs: seconds of the trajectory (default 40)")
    ck = sub.add_parser("check-config", help="load and check a configuration as run would, opening nothing "
                                             "(before a reload or a start); exit 0 if run would take it, else 2")
    ck.add_argument("--config", default="config/excavator.yaml")
    ck.add_argument("--dbc", default=None, help="DBC file (default: excavator.dbc beside the config)")
    ck.add_argument("--set", type=override_arg, action="append", metavar="KEY=VALUE", help="an override run is given too")
    d = sub.add_parser("demo", help="run simulator + controller as two processes and summarise the run")
    d.add_argument("--config", default="config/excavator.yaml")
    d.add_argument("--set", type=override_arg, action="append", metavar="KEY=VALUE", help="override a config key (both processes)")
    d.add_argument("--json", action="store_true", help="print the summary as JSON")
    e = sub.add_parser("experiment", help="the paper's experiment grids (lockstep), e.g. excavator-straight-line",
                       add_help=False)
    e.add_argument("name", choices=("excavator-straight-line", "excavator-compensation", "aerial-collaborative"))
    rp = sub.add_parser("replay", help="re-run the controller on a recorded log's inputs and compare outputs")
    rp.add_argument("mcap", help="a controller log (logs/*_firmware_*.mcap)")
    rp.add_argument("--set", type=override_arg, action="append", metavar="KEY=VALUE", help="change a config key for the replay")
    rp.add_argument("--json", action="store_true")
    ex = sub.add_parser("export", help="a run's raw CAN frames as candump -L text or BLF")
    ex.add_argument("mcap")
    ex.add_argument("--format", choices=("candump", "blf"), required=True)
    ex.add_argument("--out", required=True)
    ex.add_argument("--channel", default="vcan0", help="interface name written into the log")
    rep = sub.add_parser("report", help="PNG plots and a Markdown summary of an excavator or aerial run")
    rep.add_argument("mcap", help="a controller log (logs/*_firmware_*.mcap)")
    rep.add_argument("--out", default=None, help="folder (default: beside the log)")
    sub.add_parser("identify", help="identify the gravity parameters from static poses (lockstep or --hil); "
                                   "--recursive: follow a payload in slow motion", add_help=False)
    sub.add_parser("busload", help="bus load of the message set per rate and bit rate, classic and FD", add_help=False)
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["run"]:
        from drivers import start_signals
        start_signals.keep_until_loop()     # the loop acts on a stop or hangup sent while it starts
    if argv[:1] == ["identify"]:
        from rig.identify import main as identify_main
        return identify_main(argv[1:])
    if argv[:1] == ["busload"]:
        from rig.busload import main as busload_main
        return busload_main(argv[1:])
    if argv[:1] == ["experiment"] and len(argv) > 1 and not argv[1].startswith("-"):
        # the experiment has its own options; the rig package composes controller and plant
        # in one process, so it is reached only from this front door (never from the loop)
        if argv[1] == "excavator-compensation":
            from rig.compensation import main as compensation_main
            return compensation_main(argv[2:])
        if argv[1] == "aerial-collaborative":
            from rig.aerial_experiment import main as aerial_main
            return aerial_main(argv[2:])
        if argv[1] != "excavator-straight-line":
            ap.parse_args(argv)   # prints the allowed names and exits
        from rig.experiment import main as experiment_main
        return experiment_main(argv[2:])
    args = ap.parse_args(argv)
    if args.cmd == "check-config":
        from drivers.config_check import check_file
        from drivers.errors import ConfigError
        from firmware_py.hardware.excavator_can import bus_names
        try:
            print(f"OK: {check_file(args.config, _overrides(args.set), args.dbc, bus_names)}")
        except ConfigError as exc:
            print(f"error: {args.config}: {exc}", file=sys.stderr)
            return 2
        return 0
    if args.cmd == "demo":
        from firmware_py.demo import main_demo
        return main_demo(args.config, args.set or [], args.json)
    if args.cmd == "report":
        from firmware_py.report import main as report_main
        return report_main(args.mcap, args.out)
    if args.cmd == "export":
        from drivers.can.recording import export
        try:
            n = export(args.mcap, args.out, args.format, args.channel)
        except (ValueError, OSError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        print(f"{n} frames written to {args.out}")
        return 0
    if args.cmd == "replay":
        from firmware_py.replay import main as replay_main
        return replay_main(args.mcap, _overrides(args.set), args.json)
    if args.cmd == "run" and is_aerial(args.config):
        from firmware_py.aerial.service import run_aerial
        return run_aerial(args.config, _overrides(args.set), args.law or "ntsm", not args.no_dcc,
                          40.0 if args.duration is None else args.duration)
    if args.cmd == "run":
        aerial_only = [o for o, given in (("--duration", args.duration is not None), ("--law", args.law is not None),
                                          ("--no-dcc", args.no_dcc)) if given]
        if aerial_only:
            # silently ignored, they would let a user believe the excavator ran as asked
            print(f"firmware-py run: {', '.join(aerial_only)}: only for an aerial configuration; "
                  f"{args.config} is an excavator's (its task sets the run's length and law)", file=sys.stderr)
            return 2
        from firmware_py.service import run
        return run(args.config, args.dbc, _overrides(args.set))
    return 2


if __name__ == "__main__":
    sys.exit(main())
