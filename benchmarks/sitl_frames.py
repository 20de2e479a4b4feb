"""Frames per second and per-frame latency of ``copterlab sitl`` (docs/performance.md).

    python benchmarks/sitl_frames.py [--frames 20000] [--airframe tricopter] [--pin]

The server runs in a child process exactly as ``copterlab sitl`` serves (the library's
``serve`` on a loopback UDP socket); this process is ArduPilot's side in lock step, as
SITL runs by default: a servo packet out, wait for the JSON reply, the next packet.
Reported per case (frame rate, sensor profile): frames/s sustained over the run, the
round-trip latency percentiles, and, in process, the time of the compiled frame call
alone and of formatting the reply, so the round trip splits into the model, the JSON
and the two UDP hops. The load average is printed with the numbers: the machine is
shared, and the client and server each want a core.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import socket
import time

import numpy as np


def _child(port: int, airframe: str, profile: str, ready, stop, cpu: int | None) -> None:
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})  # the server on one core
    from copterlab.airframe import load_airframe
    from copterlab.sitl import SitlVehicle, encode_packet
    from copterlab.sitl.server import bind, serve

    a = load_airframe(airframe)
    SitlVehicle(a, profile=profile).feed(encode_packet(400, 0, [0] * 16))  # load the kernel
    v = SitlVehicle(a, profile=profile)
    sock = bind(port)
    ready.set()
    serve(v, sock, stop=stop.is_set, poll_s=0.05)


def _free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def round_trips(airframe: str, profile: str, rate: int, frames: int,
                pin: bool = False) -> dict:
    """Lock-step frames against a server in another process: frames/s and latency."""
    from copterlab.sitl import encode_packet

    ctx = multiprocessing.get_context("spawn")
    port = _free_port()
    ready, stop = ctx.Event(), ctx.Event()
    cpus = sorted(os.sched_getaffinity(0))
    pin = pin and len(cpus) >= 2
    proc = ctx.Process(target=_child, args=(port, airframe, profile, ready, stop,
                                            cpus[0] if pin else None))
    proc.start()
    mine = os.sched_getaffinity(0)
    if pin:
        os.sched_setaffinity(0, {cpus[1]})  # the client on another
    ready.wait(600)
    c = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    c.bind(("127.0.0.1", 0))
    c.settimeout(30)
    addr = ("127.0.0.1", port)
    hover = [1550, 1550, 0, 1550, 0, 0, 1500] if airframe.startswith("tri") else [1450] * 4
    packets = [encode_packet(rate, k, hover) for k in range(frames)]
    lat = np.empty(frames)
    warm = min(500, frames // 10)
    for k in range(warm):
        c.sendto(packets[k], addr)
        c.recv(4096)
    t0 = time.perf_counter()
    for k in range(warm, frames):
        t = time.perf_counter()
        c.sendto(packets[k], addr)
        c.recv(4096)
        lat[k] = time.perf_counter() - t
    wall = time.perf_counter() - t0
    stop.set()
    proc.join(30)
    os.sched_setaffinity(0, mine)
    lat = lat[warm:] * 1e6
    return {"frames_per_s": (frames - warm) / wall,
            "frames_per_s_p50": 1e6 / float(np.median(lat)),
            "latency_p50_us": float(np.median(lat)),
            "latency_p99_us": float(np.percentile(lat, 99)),
            "latency_max_us": float(lat.max())}


def in_process(airframe: str, profile: str, rate: int, frames: int) -> dict:
    """The frame call alone (parse, map, physics, sensors, outputs, log) and the JSON."""
    from copterlab.airframe import load_airframe
    from copterlab.sitl import SitlVehicle, encode_packet

    a = load_airframe(airframe)
    v = SitlVehicle(a, profile=profile)
    hover = [1550, 1550, 0, 1550, 0, 0, 1500] if airframe.startswith("tri") else [1450] * 4
    bufs = [np.frombuffer(encode_packet(rate, k, hover), dtype=np.uint8)
            for k in range(frames)]
    v.feed(bytes(bufs[0]))
    t_call = np.empty(frames - 1)
    t_json = np.empty(frames - 1)
    clock = time.perf_counter
    for k in range(1, frames):
        v.buf[:40] = bufs[k]
        t = clock()
        code = v.handle(40)
        t1 = clock()
        v.reply(code)
        t_call[k - 1] = t1 - t
        t_json[k - 1] = clock() - t1
    # medians: the machine is shared, a mean carries every preemption
    return {"frame_call_us": 1e6 * float(np.median(t_call)),
            "json_us": 1e6 * float(np.median(t_json)), "sub_steps": int(v.S[2])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=20000)
    ap.add_argument("--airframe", default="tricopter")
    ap.add_argument("--pin", action="store_true",
                    help="server on the first CPU, client on the second")
    args = ap.parse_args()
    rows = []
    for rate, profile in ((1200, "ideal"), (400, "ideal"), (400, "pixhawk")):
        load0 = os.getloadavg()[0]
        r = round_trips(args.airframe, profile, rate, args.frames, pin=args.pin)
        r |= in_process(args.airframe, profile, rate, min(args.frames, 20000))
        r |= {"rate_hz": rate, "profile": profile, "load_1min": round(load0, 2),
              "cpus": os.cpu_count(), "pinned": args.pin}
        rows.append(r)
        print(json.dumps(r))
    print("\n| frames | profile | sub-steps | frames/s sustained | 1 / median round trip | "
          "latency p50 / p99 (µs) | frame call (µs) | JSON (µs) | load (1 min) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['rate_hz']} Hz | {r['profile']} | {r['sub_steps']} | "
              f"{r['frames_per_s']:.0f} | {r['frames_per_s_p50']:.0f} | "
              f"{r['latency_p50_us']:.0f} / "
              f"{r['latency_p99_us']:.0f} | {r['frame_call_us']:.1f} | {r['json_us']:.1f} | "
              f"{r['load_1min']} |")


if __name__ == "__main__":
    main()
