"""sim-hil command line."""
from __future__ import annotations

import argparse
import sys

from drivers.config import cli_number, override_arg
from drivers.config import parse_overrides as _overrides


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="sim-hil", description="HIL plant simulator")
    sub = ap.add_subparsers(dest="cmd", required=True)
    e = sub.add_parser("excavator", help="simulate the excavator and its ECUs on the configured CAN bus")
    e.add_argument("--config", default="config/excavator.yaml")
    e.add_argument("--dbc", default=None)
    e.add_argument("--duration", type=cli_number("seconds", 0.0, lo_open=False), default=None, help="seconds of simulated time (default: config; 0: until SIGTERM)")
    e.add_argument("--set", type=override_arg, action="append", metavar="KEY=VALUE", help="override a config key")
    m = sub.add_parser("multicopter", help="N virtual PX4 vehicles on MAVLink/UDP (PX4 SITL ports)")
    m.add_argument("--config", default="config/aerial.yaml")
    m.add_argument("--duration", type=cli_number("seconds", 0.0, lo_open=False), default=0.0, help="seconds (0: until SIGTERM)")
    m.add_argument("--set", type=override_arg, action="append", metavar="KEY=VALUE", help="override a config key")
    pl = sub.add_parser("play", help="play a run's recorded CAN frames onto the configured bus (like canplayer), "
                                     "or an aerial run's MAVLink datagrams onto UDP")
    pl.add_argument("mcap")
    pl.add_argument("--config", default=None, help="which bus or ports to play onto (default: config/excavator.yaml, "
                                                   "config/aerial.yaml for an aerial log)")
    pl.add_argument("--rate", type=cli_number("a speed-up factor", 0.0), default=1.0, help="speed-up factor (2 = twice as fast)")
    pl.add_argument("--directions", default="tx", help="rx, tx or rx,tx: which of the recorded frames to send")
    pl.add_argument("--set", type=override_arg, action="append", metavar="KEY=VALUE")
    a = sub.add_parser("accuracy", help="integration error: replay a run's coil currents at the configured "
                                        "step and at a 4x finer one, compare bucket tips")
    a.add_argument("mcap", help="a simulator log (logs/*_sim_*.mcap)")
    a.add_argument("--config", default=None, help="default: the configuration recorded in the log")
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] in (["excavator"], ["multicopter"]):
        from drivers import start_signals
        start_signals.keep_until_loop()     # the loop acts on a stop or hangup sent while it starts
    args = ap.parse_args(argv)
    if args.cmd == "accuracy":
        return _accuracy(args.mcap, args.config)
    if args.cmd == "play":
        dirs = [d for d in args.directions.split(",") if d]
        if not dirs or any(d not in ("rx", "tx") for d in dirs):
            print(f"error: --directions {args.directions!r}: expected rx, tx or rx,tx", file=sys.stderr)
            return 2
        return _play(args)
    if args.cmd in ("excavator", "multicopter"):
        from drivers.config_check import wrong_kind
        why = wrong_kind(args.config, "aerial" if args.cmd == "multicopter" else "excavator")
        if why:
            print(f"<3>sim-hil {args.cmd}: configuration refused: {why}", file=sys.stderr)
            return 2
    if args.cmd == "multicopter":
        from sim_hil.multicopter.runner import run_multicopter
        return run_multicopter(args.config, args.duration, _overrides(args.set))
    if args.cmd == "excavator":
        from sim_hil.runner import run_excavator
        return run_excavator(args.config, args.dbc, args.duration, _overrides(args.set))
    return 2


def _play(args) -> int:
    from drivers.mcap_read import read_mcap
    if "/mavlink/tx" in read_mcap(args.mcap).topics:
        return _play_mavlink(args)
    args.config = args.config or "config/excavator.yaml"
    from drivers.can.bus import open_bus
    from drivers.can.recording import play
    from drivers.errors import HilError
    from drivers.process import load_config
    try:
        cfg = load_config(args.config, _overrides(args.set))
        bus = open_bus(cfg["bus"])
    except (HilError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        n = play(args.mcap, bus, args.rate, tuple(d for d in args.directions.split(",") if d))
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    finally:
        bus.close()
    print(f"{n} frames played onto {cfg['bus']['interface']} {cfg['bus']['channel']}")
    return 0


def _play_mavlink(args) -> int:
    from drivers import aerial_config
    from drivers.config import set_path
    from drivers.errors import HilError
    from drivers.mavlink_recording import play
    try:
        cfg = aerial_config.load(args.config or "config/aerial.yaml")
        for k, v in _overrides(args.set).items():
            cfg = set_path(cfg, k, v)
        cfg = aerial_config.load_dict(cfg)
        link = cfg["link"]
        n = play(args.mcap, link["host"], link["vehicle_base_port"], link["client_base_port"], args.rate,
                 tuple(d for d in args.directions.split(",") if d))
    except (HilError, OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{n} MAVLink datagrams played to {link['host']} (vehicles from port {link['vehicle_base_port']}, "
          f"clients from {link['client_base_port']})")
    return 0


def _accuracy(path: str, config: str | None) -> int:
    import json

    from drivers import excavator_config
    from drivers.mcap_read import read_mcap
    from sim_hil.accuracy import tip_error_vs_fine

    log = read_mcap(path)
    cfg = excavator_config.load(config) if config else excavator_config.check(log.metadata["config"]["resolved"])
    currents = [tuple(g["coil_current_a"]) for _, g in log.topic("/sim/ground_truth")]
    if not currents:
        print(f"{path}: no /sim/ground_truth records", file=sys.stderr)
        return 2
    hold = cfg["simulation"]["sensor_period_s"]
    r = tip_error_vs_fine(cfg, currents, hold)
    print(json.dumps(r))
    print(f"RK4 at {r['step_s'] * 1e3:.2f} ms vs {r['reference_step_s'] * 1e3:.3f} ms over {len(currents) * hold:.1f} s: "
          f"max bucket-tip difference {r['max_tip_difference_m'] * 1e3:.3f} mm", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
