"""Real-time pacing of a live session, against an empty paced loop measured in the same run.

    python benchmarks/bench_realtime.py                 # 30 s session + 10 s baseline
    python benchmarks/bench_realtime.py --duration 60
    python benchmarks/bench_realtime.py --busy 1        # ... with one busy-loop process beside it

The session is what ``aerialmanip teleop`` runs (hover at 1.5 m, SE(3) control, observer
compensation, its own process, 4 ms chunks), flown by a scripted operator that sends a
velocity command every 33 ms (a figure of constant-speed legs) through the session's
input queue while a subscriber drains the 60 Hz state stream, as the console does.
The baseline is the same pacer (:class:`aerialmanip.live.session.Pacer`) in its own
process with no simulation in the chunks: the lateness this machine's scheduler gives
to a sleeping process, whatever its load.  Printed: real-time factor (simulated over
wall time), lateness p50/p99/max, overruns, the state stream's wall rate, and the
session's lateness p99 as a ratio to the baseline's.  The load average is printed too:
on a shared machine it explains most of the spread.

The session asks for real-time scheduling as ``aerialmanip teleop`` does (SCHED_FIFO
where the system allows it; ``--normal-priority``: not); the baseline runs at normal
priority.  ``--busy N`` runs N busy-loop processes (``while True: pass``) beside both runs, from
before the baseline until the session ends: the load a user's other work puts on the
machine.  The goal with one (issue 19): real-time factor >= 0.99 and lateness p99 < 5 ms;
idle: 1.00 +- 0.01 and p99 < 2 ms.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import os
import sys
import tempfile
import time


def paced_nothing(duration: float, chunk: float, results) -> None:
    from aerialmanip.live.session import Pacer

    pacer = Pacer(sim_start=0.0)
    t = 0.0
    while t < duration:
        t += chunk
        pacer.wait(t)
    results.put(pacer.totals())


def busy_loop() -> None:
    while True:
        pass


def start_busy(count: int) -> list:
    context = multiprocessing.get_context("spawn")
    processes = [context.Process(target=busy_loop, name=f"busy-{n}", daemon=True) for n in range(count)]
    for process in processes:
        process.start()
    return processes


def baseline(duration: float, chunk: float) -> dict:
    context = multiprocessing.get_context("spawn")
    results = context.Queue()
    process = context.Process(target=paced_nothing, args=(duration, chunk, results))
    process.start()
    totals = results.get(timeout=duration + 60)
    process.join()
    return totals


def session_run(duration: float, realtime: bool) -> dict:
    from aerialmanip.live.commands import Setpoint
    from aerialmanip.live.session import CHUNK, LiveSession

    with tempfile.TemporaryDirectory() as folder:
        session = LiveSession(record=os.path.join(folder, "bench"), quiet=True, realtime=realtime)
        states = session.subscribe()
        session.start()
        started = time.perf_counter()
        received, last_send, leg = 0, 0.0, 0
        while time.perf_counter() - started < duration:
            now = time.perf_counter()
            if now - last_send > 0.033:
                last_send = now
                leg = int((now - started) // 4.0)
                heading = leg * math.pi / 2
                session.send("bench", Setpoint(velocity_W=(0.8 * math.cos(heading), 0.8 * math.sin(heading), 0.0),
                                               source="script"))
            try:
                while True:
                    state = states.get_nowait()
                    received += 1
            except Exception:
                time.sleep(0.005)
        wall = time.perf_counter() - started
        saved = session.stop()
        if saved is None:
            raise SystemExit("bench_realtime: the session ended without saving its pacing figures")
        saved["priority"] = session.priority
    saved["state_rate_hz"] = received / wall
    saved["last_state"] = state
    saved["chunk_ms"] = CHUNK * 1e3
    return saved


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=30.0, help="session wall time, s (default 30)")
    parser.add_argument("--baseline", type=float, default=10.0, help="baseline wall time, s (default 10)")
    parser.add_argument("--busy", type=int, default=0, metavar="N",
                        help="busy-loop processes to run beside the baseline and the session (default 0)")
    parser.add_argument("--normal-priority", action="store_true",
                        help="run the session at normal priority (it asks for real-time scheduling by default)")
    args = parser.parse_args(argv)
    if args.busy < 0:
        parser.error(f"--busy must be 0 or more, got {args.busy}")
    from aerialmanip.live.session import CHUNK

    load_before = os.getloadavg()
    busy = start_busy(args.busy)
    try:
        floor = baseline(args.baseline, CHUNK)
        run = session_run(args.duration, realtime=not args.normal_priority)
    finally:
        for process in busy:
            process.terminate()
            process.join(5.0)
    load_after = os.getloadavg()
    print(f"machine: {os.cpu_count()} cores, load average {load_before[0]:.2f} before, {load_after[0]:.2f} after; "
          f"{args.busy} busy-loop process{'es' if args.busy != 1 else ''} beside the runs")
    print(f"{'':34s} {'rtf':>7s} {'p50 ms':>8s} {'p99 ms':>8s} {'max ms':>8s} {'overruns':>9s} {'chunks':>7s}")
    for name, row in (("baseline: paced empty chunks", floor), (f"session: {run['t']:.1f} s flown", run)):
        print(f"{name:34s} {row['rtf']:7.4f} {row['lateness_p50_ms']:8.3f} {row['lateness_p99_ms']:8.3f} "
              f"{row['lateness_max_ms']:8.2f} {row['overruns']:9d} {row['chunks']:7d}")
    print(f"session: {run['priority']}")
    print(f"session slowdowns (fell {0.1:g} s behind and re-anchored): {run['slowdowns']}")
    print(f"state stream: {run['state_rate_hz']:.1f} Hz received (wall clock)")
    ratio = run["lateness_p99_ms"] / floor["lateness_p99_ms"] if floor["lateness_p99_ms"] > 0 else float("nan")
    print(f"lateness p99, session / baseline: {ratio:.2f}")
    if args.busy:
        goal = run["rtf"] >= 0.99 and run["lateness_p99_ms"] < 5.0
        print(f"issue 19's goal under load (rtf >= 0.99, lateness p99 < 5 ms): {'met' if goal else 'NOT met'}")
    else:
        goal = abs(run["rtf"] - 1.0) <= 0.01 and run["lateness_p99_ms"] < 2.0
        print(f"the idle goal (rtf 1.00 +- 0.01, lateness p99 < 2 ms): {'met' if goal else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
