import os
import signal
import subprocess
import sys
from contextlib import contextmanager
from drivers.children import popen_child

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BIN = os.path.dirname(sys.executable)


@contextmanager
def vehicles(tmp_path, vport: int, cport: int, duration_s: float, extra_sets=(), stderr=subprocess.DEVNULL):
    """`sim-hil multicopter` as its own process on the tests' own ports; SIGTERM at the end."""
    p = popen_child([os.path.join(BIN, "sim-hil"), "multicopter", "--config", os.path.join(ROOT, "config", "aerial.yaml"),
                          "--set", f"link.vehicle_base_port={vport}", "--set", f"link.client_base_port={cport}",
                          "--set", f"logging.directory={tmp_path}", "--duration", str(duration_s),
                     *[x for kv in extra_sets for x in ("--set", kv)]],
                    stdout=subprocess.PIPE, stderr=stderr, text=True)
    try:
        assert p.stdout.readline().strip() == "READY"
        yield p
    finally:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
        p.wait(timeout=20)
