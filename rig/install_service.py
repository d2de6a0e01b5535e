"""`make install-service`: deploy the controller as a systemd service, the way a rig runs it.

Not from the development checkout: the unit is sandboxed (DynamicUser, ProtectHome,
ProtectSystem=strict, PrivateTmp), so an interpreter or a checkout under /root, /home or /tmp
is invisible to it — the service would die with 203/EXEC.  Instead, idempotently:
  1. a virtual environment at <prefix>/venv from a system interpreter under /usr (default
     /usr/bin/python3), with this checkout installed into it (not editable);
  2. the configuration and the DBC in <etc> (an existing configuration is kept: it is the
     operator's; the DBC is the protocol and is replaced).  Before anything is written, the
     configuration each unit will run (a kept one, else this checkout's, with the --set overrides)
     is loaded with this version's schema: one it refuses stops the install there, naming the
     key, with the installed version left as it was, rather than a service that fails at its
     next start;
  3. the units rendered from config/systemd/firmware-py.service (the excavator, started at boot)
     and firmware-py-aerial.service (one flight per start, its MAVLink signing key a systemd
     credential from <etc>/mavlink.key), each gated by `systemd-analyze verify` (stderr must be
     empty) and `security --offline=true` (exposure <= 5.0), then installed into <unit-dir> and
     systemd reloaded if it is running.  The aerial configuration goes to <etc> as well; the key
     is the operator's to make (the unit's header says how) and is never written here.
"""
from __future__ import annotations

import argparse
import filecmp
import re
import shutil
import subprocess
import sys
from pathlib import Path

from drivers.config import override_arg

ROOT = Path(__file__).resolve().parents[1]
TEMPLATE = ROOT / "config" / "systemd" / "firmware-py.service"
AERIAL_TEMPLATE = ROOT / "config" / "systemd" / "firmware-py-aerial.service"


class InstallError(RuntimeError):
    pass


def say(msg: str) -> None:
    print(f"install-service: {msg}", flush=True)


def render(prefix: Path, config: Path, extra_sets=(), install_section: bool = True, template: Path = TEMPLATE,
           extra_args=()) -> str:
    """A unit from its template: @PREFIX@, @CONFIG@, @ETC@ (the configuration's directory) and
    @DOCS@ filled in; extra_sets as `--set` and extra_args as they are appended to ExecStart
    (the last of an option given twice wins)."""
    text = template.read_text().replace("@PREFIX@", str(prefix)).replace("@CONFIG@", str(config))
    text = text.replace("@ETC@", str(config.parent)).replace("@DOCS@", str(prefix / "docs" / "systemd.md"))
    tail = "".join(f" --set {s}" for s in extra_sets) + "".join(f" {a}" for a in extra_args)
    if tail:
        text = re.sub(r"^(ExecStart=.*)$", lambda m: m.group(1) + tail, text, count=1, flags=re.M)
    if not install_section:
        text = text.split("[Install]")[0]
    return text


def gate(unit: Path) -> float:
    """systemd-analyze verify and security; returns the exposure score."""
    v = subprocess.run(["systemd-analyze", "verify", str(unit)], capture_output=True, text=True, timeout=120)
    if v.returncode != 0 or v.stderr.strip():
        raise InstallError(f"systemd-analyze verify {unit}: {v.stderr.strip() or v.returncode}")
    s = subprocess.run(["systemd-analyze", "security", "--offline=true", "--threshold=50", str(unit)],
                       capture_output=True, text=True, timeout=120)
    m = re.search(r"Overall exposure level for \S+: ([0-9.]+)", s.stdout)
    if s.returncode != 0 or not m:
        raise InstallError(f"systemd-analyze security {unit}: exposure above 5.0 or unreadable:\n{s.stdout[-800:]}")
    return float(m.group(1))


def deploy_venv(prefix: Path, python: str) -> Path:
    if not Path(python).exists():
        raise InstallError(f"--python {python}: no such interpreter (a system Python under /usr is needed)")
    if not python.startswith("/usr/"):
        raise InstallError(f"--python {python}: the sandboxed service cannot see it; use one under /usr")
    venv = prefix / "venv"
    if not (venv / "bin" / "python").exists():
        say(f"creating {venv} with {python}")
        subprocess.run([python, "-m", "venv", str(venv)], check=True)
    say(f"installing {ROOT} into {venv}")
    r = subprocess.run([str(venv / "bin" / "python"), "-m", "pip", "install", "--quiet", "--upgrade",
                        "--force-reinstall", "--no-deps", str(ROOT)], capture_output=True, text=True)
    if r.returncode == 0:
        r = subprocess.run([str(venv / "bin" / "python"), "-m", "pip", "install", "--quiet", str(ROOT)],
                           capture_output=True, text=True)
    if r.returncode != 0:
        raise InstallError(f"pip install into {venv} failed:\n{r.stderr[-1500:]}")
    shutil.copy2(ROOT / "README.md", prefix / "README.md")
    shutil.copytree(ROOT / "docs", prefix / "docs", dirs_exist_ok=True)     # the units' Documentation=
    return venv


def install_config(etc: Path, name: str = "excavator.yaml") -> Path:
    etc.mkdir(parents=True, exist_ok=True)
    cfg = etc / name
    src = ROOT / "config" / name
    if not cfg.exists():
        shutil.copy2(src, cfg)
    elif not filecmp.cmp(src, cfg, shallow=False):
        say(f"{cfg} differs from this checkout's and is kept (the operator's); compare with {src}")
    if name == "excavator.yaml":
        shutil.copy2(ROOT / "config" / "excavator.dbc", etc / "excavator.dbc")
    return cfg


def _sets(text: str) -> list[str]:
    """The KEY=VALUE of each `--set KEY=VALUE` in a unit's ExecStart or in extra arguments."""
    return re.findall(r"--set\s+(\S+)", text)


def check_configs(etc: Path, extra_sets=(), aerial_args=()) -> list[tuple[Path, bool]]:
    """Each configuration the services will run, loaded as they will load it (`firmware-py
    check-config`): the operator's kept file in <etc>, else this checkout's, with the --set
    overrides of the unit's ExecStart and of this install.  Raises InstallError naming the file
    and the refused key; returns (path, kept) for each."""
    from drivers.config import parse_overrides
    from drivers.config_check import check_file
    from drivers.errors import ConfigError
    from firmware_py.hardware.excavator_can import bus_names
    excavator_sets = parse_overrides([*_sets(TEMPLATE.read_text()), *extra_sets])
    aerial_sets = parse_overrides([*_sets(AERIAL_TEMPLATE.read_text()), *_sets(" ".join(aerial_args))])
    # the key is a credential: the service reads it from $CREDENTIALS_DIRECTORY, a copy of
    # <etc>/mavlink.key, which the operator may not have made yet (the unit then does not start)
    if aerial_sets.get("link.signing_key_file") == "mavlink-key":
        key = etc / "mavlink.key"
        if key.exists():
            aerial_sets["link.signing_key_file"] = str(key)
        else:
            del aerial_sets["link.signing_key_file"]
    checked = []
    # the DBC is this checkout's: the install replaces the one in <etc>
    dbc = str(ROOT / "config" / "excavator.dbc")
    for name, load in (("excavator.yaml", lambda p: check_file(p, excavator_sets, dbc, bus_names)),
                       ("aerial.yaml", lambda p: check_file(p, aerial_sets))):
        kept = (etc / name).exists()
        cfg = etc / name if kept else ROOT / "config" / name
        try:
            load(cfg)
        except ConfigError as exc:
            whose = "kept: it is the operator's" if kept else "this checkout's"
            fix = (f"bring the file up to date (compare with {ROOT / 'config' / name}) or move it aside to take "
                   "this version's" if kept else "correct it or the --set given")
            raise InstallError(f"{cfg} ({whose}) is refused by this version: {exc}. Nothing was installed; "
                               f"{fix}, then run the install again") from None
        checked.append((cfg, kept))
    return checked


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m rig.install_service")
    ap.add_argument("--prefix", default="/opt/firmware-py")
    ap.add_argument("--etc", default="/etc/firmware-py")
    ap.add_argument("--unit-dir", default="/etc/systemd/system")
    ap.add_argument("--python", default="/usr/bin/python3")
    ap.add_argument("--set", type=override_arg, action="append", default=[], help="a --set KEY=VALUE added to ExecStart")
    ap.add_argument("--aerial-arg", action="append", default=[],
                    help="an argument added to the aerial unit's ExecStart (e.g. '--duration 20')")
    ap.add_argument("--no-install-section", action="store_true", help="leave out [Install] (tests)")
    ap.add_argument("--no-reload", action="store_true")
    a = ap.parse_args(argv)
    prefix, etc, unit_dir = Path(a.prefix), Path(a.etc), Path(a.unit_dir)
    try:
        for cfg_path, kept in check_configs(etc, a.set, a.aerial_arg):
            if kept:
                say(f"{cfg_path} (kept, the operator's) loads with this version")
        prefix.mkdir(parents=True, exist_ok=True)
        deploy_venv(prefix, a.python)
        cfg = install_config(etc)
        aerial_cfg = install_config(etc, "aerial.yaml")
        unit_dir.mkdir(parents=True, exist_ok=True)
        unit = unit_dir / "firmware-py.service"
        unit.write_text(render(prefix, cfg, a.set, not a.no_install_section))
        score = gate(unit)
        aerial = unit_dir / "firmware-py-aerial.service"
        aerial.write_text(render(prefix, aerial_cfg, template=AERIAL_TEMPLATE, extra_args=a.aerial_arg))
        aerial_score = gate(aerial)
    except (InstallError, OSError, subprocess.CalledProcessError) as exc:
        print(f"install-service: error: {exc}", file=sys.stderr)
        return 2
    say(f"{unit} installed (systemd-analyze verify clean, exposure {score:.1f})")
    say(f"{aerial} installed (verify clean, exposure {aerial_score:.1f}); it needs {etc / 'mavlink.key'} "
        f"(root-only) to start, and flies once per `systemctl start firmware-py-aerial`")
    if not a.no_reload and Path("/run/systemd/system").is_dir():
        subprocess.run(["systemctl", "daemon-reload"], check=False)
        say("systemd reloaded; start with: systemctl start firmware-py")
    elif not a.no_reload:
        say("systemd is not running here; the unit takes effect at its next start")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
