#!/usr/bin/python3
"""Soak test: several robots replay a dataset into one semmapd, over and over,
for a set time; prints the server's resident memory, object count, frame and
error counters every few seconds, and at the end whether memory stayed flat
after the warm-up.

    tests/soak/soak.py [--semmapd build/server/semmapd] [--semmapctl build/clients/semmapctl/semmapctl]
                       [--data tests/data/redkitchen-sample] [--streams 4] [--minutes 5] [--out out/soak]

The server keeps a bounded history (server.watch_history_events, the change
log's retention); with the defaults (100 000 events) that history fills for
a long time, which is growth by design, so the soak runs with a small one
(--history, default 5000) to show what is left: the map itself, which
stops growing once every object has been seen. The warm-up lasts
--warmup-minutes and at least until that history is full (the `history`
column, semmap_watch_history_events). Exit code 0 when memory grew by at most
--max-growth (default 10 %) between the end of the warm-up and the end, and
no replay failed; 1 otherwise (also when the history never filled). It never
fails on speed.
"""

from __future__ import annotations

import argparse
import re
import signal
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def rss_mib(pid: int, field: str = "VmRSS") -> float:
    """Resident memory (VmRSS), or one part of it: RssAnon (the heap, what a
    leak grows) or RssFile (mapped code and files, which grows as code paths
    run for the first time)."""
    status = Path(f"/proc/{pid}/status").read_text()
    return int(re.search(rf"{field}:\s+(\d+) kB", status).group(1)) / 1024.0


def metrics(http: str) -> dict:
    text = urllib.request.urlopen(f"http://{http}/metrics", timeout=30).read().decode()
    values: dict = {}
    for line in text.splitlines():
        m = re.match(r'(semmap_\w+)\{map="soak"\} (\S+)$', line)
        if m:
            values[m.group(1)] = float(m.group(2))
    return values


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--semmapd", default=str(REPO / "build/server/semmapd"))
    parser.add_argument("--semmapctl", default=str(REPO / "build/clients/semmapctl/semmapctl"))
    parser.add_argument("--data", default=str(REPO / "tests/data/redkitchen-sample"))
    parser.add_argument("--streams", type=int, default=4)
    parser.add_argument("--minutes", type=float, default=5.0)
    parser.add_argument("--warmup-minutes", type=float, default=1.0)
    parser.add_argument("--interval-s", type=float, default=15.0)
    parser.add_argument("--history", type=int, default=5000)
    parser.add_argument("--max-growth", type=float, default=0.10)
    parser.add_argument("--out", default=str(REPO / "out/soak"))
    args = parser.parse_args()

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for suffix in ("", "-wal", "-shm"):
        Path(f"{out}/semmap.db{suffix}").unlink(missing_ok=True)
    log = open(out / "semmapd.log", "wb")
    server = subprocess.Popen(
        [args.semmapd, "--grpc", "127.0.0.1:0", "--http", "127.0.0.1:0", "--db", str(out / "semmap.db"),
         f"--server.watch_history_events={args.history}", f"--server.change_log_retention={args.history}"],
        stdout=log, stderr=subprocess.STDOUT)
    grpc = http = None
    for _ in range(600):
        m = re.search(r"listening grpc=(\S+) http=(\S+)", (out / "semmapd.log").read_text(errors="replace"))
        if m:
            grpc, http = m.groups()
            break
        if server.poll() is not None:
            print((out / "semmapd.log").read_text(errors="replace"), file=sys.stderr)
            return 1
        time.sleep(0.05)
    if not grpc:
        server.kill()
        print("semmapd did not start", file=sys.stderr)
        return 1

    deadline = time.monotonic() + args.minutes * 60.0
    replays = [0] * args.streams
    failures: list = []

    def robot(index: int) -> None:
        while time.monotonic() < deadline:
            done = subprocess.run(
                [args.semmapctl, "--server", grpc, "--map", "soak", "replay", args.data, "--robot", f"robot-{index}",
                 "--quiet"], capture_output=True, text=True)
            if done.returncode != 0:
                failures.append(f"robot-{index}: {done.stderr.strip()[:300]}")
                time.sleep(1.0)
            else:
                replays[index] += 1

    threads = [threading.Thread(target=robot, args=(i,), daemon=True) for i in range(args.streams)]
    started = time.monotonic()
    for t in threads:
        t.start()

    print(f"semmapd pid {server.pid}, grpc {grpc}, {args.streams} robots replaying {args.data} into map 'soak' "
          f"for {args.minutes:g} min (history {args.history} events)")
    print(f"{'t s':>6} {'RSS MiB':>8} {'anon MiB':>8} {'objects':>8} {'frames':>8} {'rejected':>8} {'dropped':>8} "
          f"{'history':>8} {'replays':>8} {'failures':>8}")
    samples = []
    while True:
        now = time.monotonic()
        m = metrics(http) if server.poll() is None else {}
        sample = (now - started, rss_mib(server.pid) if server.poll() is None else float("nan"),
                  m.get("semmap_objects", 0), m.get("semmap_frames_applied_total", 0),
                  m.get("semmap_frames_rejected_total", 0), m.get("semmap_frames_dropped_total", 0),
                  m.get("semmap_watch_history_events", 0),
                  rss_mib(server.pid, "RssAnon") if server.poll() is None else float("nan"))
        samples.append(sample)
        print(f"{sample[0]:6.0f} {sample[1]:8.1f} {sample[7]:8.1f} {sample[2]:8.0f} {sample[3]:8.0f} {sample[4]:8.0f} {sample[5]:8.0f} "
              f"{sample[6]:8.0f} {sum(replays):8d} {len(failures):8d}", flush=True)
        if now >= deadline or server.poll() is not None:
            break
        time.sleep(min(args.interval_s, max(0.0, deadline - time.monotonic())))
    for t in threads:
        t.join(timeout=600)

    server.send_signal(signal.SIGTERM)
    code = server.wait(timeout=60)
    # Warm once the history holds as many events as it may (it evicts whole
    # frames, so "full" is within one frame's events of the capacity).
    history_full = next((s[0] for s in samples if s[6] >= args.history * 0.99), None)
    warm = [s for s in samples
            if s[0] >= args.warmup_minutes * 60.0 and history_full is not None and s[0] >= history_full]
    if len(warm) < 2:
        print(f"\nthe warm-up (history full at {history_full} s, --warmup-minutes {args.warmup_minutes:g}) did not "
              "end before the run did: run longer (--minutes) or with a smaller --history")
        return 1
    baseline, final = warm[0][1], warm[-1][1]
    growth = (final - baseline) / baseline if baseline else 0.0
    anon_baseline, anon_final = warm[0][7], warm[-1][7]
    print(f"\nhistory full at {history_full:.0f} s; RSS after warm-up (t = {warm[0][0]:.0f} s) {baseline:.1f} MiB, "
          f"at the end {final:.1f} MiB ({growth * 100:+.1f} %; of it anonymous {anon_baseline:.1f} -> "
          f"{anon_final:.1f} MiB); {sum(replays)} replays, {len(failures)} failed; semmapd exited with {code}")
    for f in failures[:5]:
        print("failure:", f)
    flat = growth <= args.max_growth
    print("memory flat after warm-up" if flat else f"memory grew by more than {args.max_growth * 100:.0f} %")
    return 0 if flat and not failures and code == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
