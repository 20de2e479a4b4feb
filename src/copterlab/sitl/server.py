"""The UDP server of ArduPilot's JSON SITL interface, and the run folder of a session
(layer 10).

:func:`serve` binds a UDP port (ArduPilot's default 9002), flies each datagram through
a :class:`~copterlab.sitl.vehicle.SitlVehicle` and sends the reply to the address the
datagram came from (ArduPilot's readme: the physics replies to whoever sent the
frame). Bad datagrams are counted, logged (the first few of each kind, then every
1000th) and dropped. The session ends on Ctrl-C (SIGINT), SIGTERM, ``stop()`` returning
True, ``max_frames`` or ``idle_s`` without a datagram, or a non-finite state; then
:func:`write_run` writes the run folder: the flight as flown (``log.csv``,
``summary.json``, ``log.ulg``), each flight a reset ended in ``reset-N/`` inside it.
"""

from __future__ import annotations

import errno
import signal
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from copterlab.errors import InputError
from copterlab.sitl.protocol import BAD_NAMES
from copterlab.sitl.vehicle import F_NONFINITE, F_RESET, SV_FRAMES, SV_RATE, SitlVehicle

DEFAULT_PORT = 9002
LOG_FIRST = 10  # bad datagrams logged of each kind before only every 1000th is
STOP_EVERY = 512  # frames between two calls of ``stop`` while the datagrams keep coming


@dataclass
class Session:
    """What a served session did: counters, how long, why it ended, frames/s."""

    counters: dict[str, int]
    wall_s: float
    busy_s: float  # from the first datagram to the last
    ended_by: str
    sim_time_s: float
    peers: list[str] = field(default_factory=list)

    @property
    def frames_per_s(self) -> float:
        """Frames flown per second of wall time from the first datagram to the last."""
        return self.counters["frames"] / self.busy_s if self.busy_s > 0 else 0.0

    def to_dict(self) -> dict:
        """The session as JSON-ready data."""
        return {"counters": self.counters, "wall_s": self.wall_s, "busy_s": self.busy_s,
                "ended_by": self.ended_by, "sim_time_s": self.sim_time_s,
                "frames_per_s": self.frames_per_s, "peers": self.peers}


def bind(port: int = DEFAULT_PORT, host: str = "127.0.0.1") -> socket.socket:
    """A UDP socket bound to ``host:port``; an InputError naming the port when it is in
    use or cannot be bound."""
    if not 0 <= int(port) <= 65535:
        raise InputError(f"--port: must be 0..65535, got {port}")
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind((host, int(port)))
    except OSError as exc:
        sock.close()
        if exc.errno == errno.EADDRINUSE:
            raise InputError(f"--port {port}: UDP port already in use on {host} (another "
                             "physics backend running? pick another with --port)") from None
        raise InputError(f"--port {port}: cannot bind {host}:{port} ({exc.strerror})") from None
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    return sock


def serve(vehicle: SitlVehicle, sock: socket.socket, *,
          log: Callable[[str], None] | None = None, stop: Callable[[], bool] | None = None,
          max_frames: int | None = None, idle_s: float | None = None,
          poll_s: float = 0.2) -> Session:
    """Serve ``vehicle`` on the bound ``sock`` until the session ends (module docstring).

    ``log`` receives one line per event worth telling (a peer, a reset, a dropped
    datagram); ``stop`` and ``idle_s`` are checked every ``poll_s`` without a datagram
    (the socket blocks in between), and every STOP_EVERY frames while they keep coming."""
    say = log or (lambda _m: None)
    seen: dict[str, int] = {}
    peers: list[str] = []
    buf = vehicle.buf
    handle, reply, sendto = vehicle.handle, vehicle.reply, sock.sendto
    recv = sock.recvfrom_into
    sock.settimeout(poll_s)
    t_start = time.perf_counter()
    t_first = t_last = None
    last_peer = None
    ended = "stop"
    old_term = signal.getsignal(signal.SIGTERM) if _main_thread() else None
    if old_term is not None:
        signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        while True:
            try:
                n, addr = recv(buf)
            except TimeoutError:
                now = time.perf_counter()
                if stop is not None and stop():
                    break
                if idle_s is not None and now - (t_last or t_start) > idle_s:
                    ended = "idle"
                    break
                continue
            t_last = time.perf_counter()
            if t_first is None:
                t_first = t_last
            code = handle(n)
            if code > 0 and code != F_NONFINITE:
                sendto(reply(code), addr)
                if addr != last_peer:
                    last_peer = addr
                    peer = f"{addr[0]}:{addr[1]}"
                    if peer not in peers:
                        peers.append(peer)
                    say(f"serving {peer} (frame rate {int(vehicle.S[SV_RATE])} Hz)")
                if code == F_RESET:
                    say(f"frame count restarted: the vehicle is back on the ground "
                        f"(reset {vehicle.counters()['resets']})")
                if max_frames is not None and vehicle.S[SV_FRAMES] >= max_frames:
                    ended = "max_frames"
                    break
                # a busy link never times out: ``stop`` asked every STOP_EVERY frames too
                if stop is not None and vehicle.S[SV_FRAMES] % STOP_EVERY == 0 and stop():
                    break
            elif code < 0:
                kind = BAD_NAMES[code]
                seen[kind] = seen.get(kind, 0) + 1
                if seen[kind] <= LOG_FIRST or seen[kind] % 1000 == 0:
                    say(f"dropped a bad datagram from {addr[0]}:{addr[1]} ({kind}: {n} bytes; "
                        f"{seen[kind]} so far)")
            elif code == F_NONFINITE:
                ended = "nonfinite"
                say(f"the model's state is not finite at t = {vehicle.time_s:.4f} s: stopping")
                break
    except KeyboardInterrupt:
        ended = "interrupt"
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
    wall = time.perf_counter() - t_start
    busy = (t_last - t_first) if t_first is not None else 0.0
    return Session(vehicle.counters(), wall, busy, ended, vehicle.time_s, peers)


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _raise_interrupt(signum, frame):  # SIGTERM ends a session as Ctrl-C does
    raise KeyboardInterrupt


def write_run(vehicle: SitlVehicle, session: Session, out: Path, *,
              info: dict | None = None, extra: list | None = None
              ) -> tuple[Path, dict[str, str]]:
    """The run folder of a served session at ``out``, in two phases
    (:mod:`copterlab.io.rundir`): first the flights, staged and renamed into place (the
    last flight's ``log.csv`` and ``summary.json``; each flight a reset ended in
    ``reset-N/`` with the same files), then each folder's ``log.ulg``, whose failure
    keeps the flights; ``extra``: more files of the first phase, (name, writer(folder)).
    Returns (``out``, the artefacts that failed: folder -> reason)."""
    import json

    from copterlab.io import failed_artifacts, save_result, stage, write_artifacts
    from copterlab.io.rundir import dumps_json
    from copterlab.sim.loop.core import SimResult

    a = vehicle.airframe
    flights = vehicle.flights()
    base = {"command": "sitl", "airframe": a.name, "controller": "ardupilot",
            "mission": "sitl", "sensors": vehicle.profile.name,
            "exit_status": "completed" if session.ended_by != "nonfinite" else "nonfinite",
            "session": session.to_dict(), "output_map": vehicle.output_map.rows(),
            **(info or {})}
    done: list[tuple[str, SimResult, dict]] = []  # (sub-folder, result, summary)

    def one(folder: Path, sub: str, f, index: int) -> None:
        res = SimResult(f.time_s, f.states, f.inputs, a.state_names, a.input_names,
                        tuple(s.name for s in a.servos), a.n_rotors)
        summary = res.summary() | base | {"flight": index + 1, "flights": len(flights)}
        save_result(res, folder, summary=summary)
        done.append((sub, res, summary))

    def write(folder: Path) -> None:
        if not flights:
            from copterlab.io import write_summary

            write_summary(folder, base | {"flights": 0})
            return
        for i, f in enumerate(flights[:-1]):
            sub = folder / f"reset-{i + 1}"
            sub.mkdir()
            one(sub, sub.name, f, i)
        one(folder, "", flights[-1], len(flights) - 1)
        for _name, writer in extra or ():
            writer(folder)

    out = Path(out)
    stage(write, out)
    failed: dict[str, str] = {}
    for sub, res, summary in done:
        def write_ulog(tmp: Path, res=res, summary=summary) -> None:
            from copterlab.io.ulog_export import run_ulog

            run_ulog(res.columns(), a, summary=json.loads(dumps_json(summary))).write(
                tmp / "log.ulg")

        folder = out / sub if sub else out
        for name, why in failed_artifacts(
                write_artifacts(folder, summary, [("log.ulg", write_ulog)])).items():
            failed[str(folder / name)] = why
    return out, failed
