"""ArduPilot's SITL firmware started beside the server (layer 10): ``copterlab sitl
--ardupilot PATH`` (docs/sitl.md, "Starting the firmware too").

:func:`check_firmware` and :func:`instance_for_port` refuse bad input before any work;
:class:`Firmware` runs ``arducopter --model JSON:HOST -I N --speedup S --defaults
FILE,bench.parm --wipe`` in its own folder (its output to ``arducopter.log`` there, not
a pipe that can fill), with the preset's parameter file for the server's sensor board
(:func:`copterlab.sitl.params.render_sitl_parameters`) and the bench settings
(:data:`BENCH`: no radio, no ground station to lose). ``-I N`` moves every port by
10 N: the JSON frames go to 9002 + 10 N, MAVLink listens on TCP 5760 + 10 N.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

from copterlab.errors import InputError

JSON_PORT = 9002  # ArduPilot's JSON backend port at -I 0
MAVLINK_TCP = 5760  # its first MAVLink port (SERIAL0) at -I 0
BENCH = {"FS_THR_ENABLE": 0, "FS_GCS_ENABLE": 0}  # a bench session: no radio, no GCS
LOG_NAME = "arducopter.log"


def check_firmware(path: Path) -> Path:
    """``path`` as an absolute path, or an InputError: it is not there, not a file, or
    not executable."""
    p = Path(path).expanduser()
    if not p.exists():
        raise InputError(f"--ardupilot {path}: no such file (ArduPilot's SITL build, e.g. "
                         "../shared/tools/ardupilot/arducopter)")
    if not p.is_file():
        raise InputError(f"--ardupilot {path}: not a file")
    if not os.access(p, os.X_OK):
        raise InputError(f"--ardupilot {path}: not executable (chmod +x it)")
    return p.absolute()


def instance_for_port(port: int) -> int:
    """ArduPilot's ``-I`` for a server on ``port``: the firmware sends its frames to
    9002 + 10 I, so the port must be one of those."""
    k, r = divmod(int(port) - JSON_PORT, 10)
    if r or k < 0:
        raise InputError(f"--port {port}: with --ardupilot it must be 9002 + 10 N "
                         f"(ArduPilot's -I N moves its JSON port by 10 N), e.g. 9002, 9012")
    return k


def mavlink_address(instance: int, host: str = "127.0.0.1") -> str:
    """Where a ground station connects to the firmware (pymavlink's address form)."""
    return f"tcp:{host}:{MAVLINK_TCP + 10 * instance}"


class Firmware:
    """The firmware as a child process in ``folder`` (created)."""

    def __init__(self, binary: Path, folder: Path, parm_text: str, *, instance: int,
                 speedup: float = 1.0, host: str = "127.0.0.1", parm_name: str = "vehicle",
                 extra: dict[str, float] | None = None):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        parm = self.folder / f"{parm_name}.parm"
        parm.write_text(parm_text)
        bench = self.folder / "bench.parm"
        bench.write_text("".join(f"{k},{v}\n" for k, v in
                                 (BENCH | {"SIM_SPEEDUP": speedup}).items()))
        files = [parm, bench]
        if extra:  # what a mission flown in AUTO needs (sitl.automission.plan)
            files.append(self.folder / "mission.parm")
            files[-1].write_text("".join(f"{k},{v:g}\n" for k, v in extra.items()))
        self.log_path = self.folder / LOG_NAME
        self.instance = instance
        with open(self.log_path, "w") as out:
            self.proc = subprocess.Popen(
                [str(binary), "--model", f"JSON:{host}", "-I", str(instance), "--speedup",
                 f"{speedup:g}", "--defaults", ",".join(str(f) for f in files), "--wipe"],
                cwd=self.folder, stdout=out, stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL, start_new_session=True,  # Ctrl-C: ended by us
                preexec_fn=_end_with_parent)

    def exited(self) -> bool:
        """True once the firmware's process has ended."""
        return self.proc.poll() is not None

    def last_words(self) -> str:
        """The firmware's last line of output (what it said when it stopped)."""
        try:
            lines = [ln.strip() for ln in self.log_path.read_text(errors="replace")
                     .splitlines() if ln.strip()]
        except OSError:
            lines = []
        return lines[-1] if lines else "no output"

    def stop(self, timeout: float = 10.0) -> None:
        """End the firmware (SIGTERM, then SIGKILL after ``timeout``); idempotent."""
        if self.proc.poll() is not None:
            return
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout)


def _end_with_parent() -> None:
    """In the child before exec (Linux): SIGTERM when the server's process dies, so a
    server killed outright (SIGKILL) leaves no firmware behind holding the ports."""
    if sys.platform.startswith("linux"):
        import ctypes

        pr_set_pdeathsig = 1
        ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, int(signal.SIGTERM))
