#!/usr/bin/env python3
"""Load and abuse client for `homer prompt` (issue 28), Python standard library only.

N closed-loop clients (threads) for D seconds, half on GET /api/thumb, half on POST /api/segment
(the overlay); beside them one client sends a request head at one byte a second, bodies over the
limit are sent (expect 413) and clients disconnect mid-reply. Prints requests served, 503s,
failures, p50/p99 latency and the slow client's and the abusers' outcomes; exits 1 on any failed
request (anything but 200 or a 503 that says busy), on a slow client that is not cut off with
408, or on an oversize body not refused with 413.

Usage: load_prompt_server.py HOST:PORT [--clients 200] [--seconds 60] [--max-body 1048576]
"""

import argparse
import json
import socket
import threading
import time
import urllib.parse


def request(addr, raw, timeout=60.0):
    """Sends raw bytes, returns (status, body) or raises."""
    with socket.create_connection(addr, timeout=timeout) as s:
        s.sendall(raw)
        chunks = []
        while True:
            b = s.recv(65536)
            if not b:
                break
            chunks.append(b)
    data = b"".join(chunks)
    head, _, body = data.partition(b"\r\n\r\n")
    status = int(head.split(b" ", 2)[1])
    return status, body


def get(addr, host, path):
    return request(addr, f"GET {path} HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n".encode())


def post(addr, host, path, body):
    head = (f"POST {path} HTTP/1.1\r\nHost: {host}\r\nContent-Type: application/json\r\n"
            f"Content-Length: {len(body)}\r\nConnection: close\r\n\r\n").encode()
    return request(addr, head + body)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("addr")
    ap.add_argument("--clients", type=int, default=200)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--max-body", type=int, default=1 << 20)
    args = ap.parse_args()
    host = args.addr
    h, p = args.addr.rsplit(":", 1)
    addr = (h, int(p))

    status, body = get(addr, host, "/api/scene")
    assert status == 200, (status, body[:200])
    views = [v["name"] for v in json.loads(body)["views"]]
    view = views[0]
    # A prompt for the overlay: a box in the middle of the first view.
    width, height = 0, 0
    for v in json.loads(body)["views"]:
        if v["name"] == view:
            width, height = v["width"], v["height"]
    prompt = json.dumps({"view": view, "objects": [
        {"box": [width * 0.3, height * 0.3, width * 0.7, height * 0.7]}]}).encode()
    status, body = post(addr, host, "/api/segment", prompt)
    assert status == 200, (status, body[:300])

    lock = threading.Lock()
    latencies = {"thumb": [], "overlay": []}
    counts, failures = {"ok": 0, "busy": 0}, []
    until = time.monotonic() + args.seconds

    def client(i):
        thumb = "/api/thumb?view=" + urllib.parse.quote(views[i % len(views)])
        kind = "thumb" if i % 2 == 0 else "overlay"
        while time.monotonic() < until:
            t = time.monotonic()
            try:
                if kind == "thumb":
                    status, body = get(addr, host, thumb)
                else:
                    status, body = post(addr, host, "/api/segment", prompt)
            except OSError as e:
                with lock:
                    failures.append(f"client {i}: {e!r}")
                continue
            dt = time.monotonic() - t
            with lock:
                if status == 200:
                    counts["ok"] += 1
                    latencies[kind].append(dt)
                elif status == 503 and b"busy" in body:
                    counts["busy"] += 1
                else:
                    failures.append(f"client {i}: status {status}: {body[:200]!r}")
            if status == 503:
                time.sleep(0.2)  # a client backs off before it retries

    def slow_client(result):
        t0 = time.monotonic()
        with socket.create_connection(addr, timeout=1.0) as s:
            reply = b""
            for b in f"GET /api/scene HTTP/1.1\r\nHost: {host}\r\n\r\n".encode():
                try:
                    s.sendall(bytes([b]))
                except OSError:
                    break
                try:
                    reply = s.recv(4096)  # the one-second wait between bytes
                    break
                except socket.timeout:
                    pass
        result["status"] = reply.split(b" ", 2)[1].decode() if reply else "none"
        result["seconds"] = time.monotonic() - t0

    def abuser(result):
        big, disconnects = [], 0
        while time.monotonic() < until:
            # A body over the limit: the head alone must be answered 413.
            head = (f"POST /api/segment HTTP/1.1\r\nHost: {host}\r\nContent-Type: application/json\r\n"
                    f"Content-Length: {args.max_body + 1}\r\n\r\n").encode()
            try:
                status, _ = request(addr, head, timeout=10)
                big.append(status)
            except OSError as e:
                big.append(repr(e))
            # A client that reads a few bytes of a full-size image and goes.
            try:
                s = socket.create_connection(addr, timeout=10)
                path = "/api/image?view=" + urllib.parse.quote(views[-1])
                s.sendall(f"GET {path} HTTP/1.1\r\nHost: {host}\r\n\r\n".encode())
                s.recv(16)
                s.close()
                disconnects += 1
            except OSError:
                pass
            time.sleep(0.5)
        result["oversize"] = big
        result["disconnects"] = disconnects

    slow, abuse = {}, {}
    # The slow client first, so it holds a connection (not a 503) while the others run.
    threads = [threading.Thread(target=slow_client, args=(slow,))]
    threads += [threading.Thread(target=client, args=(i,)) for i in range(args.clients)]
    threads.append(threading.Thread(target=abuser, args=(abuse,)))
    t0 = time.monotonic()
    for k, t in enumerate(threads):
        t.start()
        if k == 0:
            time.sleep(0.5)
    for t in threads:
        t.join()
    wall = time.monotonic() - t0
    def pct(kind, q):
        xs = sorted(latencies[kind])
        return xs[min(len(xs) - 1, int(q * len(xs)))] * 1e3 if xs else float("nan")

    oversize_ok = all(s == 413 or s == 503 for s in abuse["oversize"]) and 413 in abuse["oversize"]
    print(f"load: {args.clients} clients for {wall:.1f} s: {counts['ok']} requests served "
          f"({counts['ok'] / wall:.0f}/s), {counts['busy']} answered 503 busy, {len(failures)} failed")
    for kind in ("thumb", "overlay"):
        print(f"  {kind}: {len(latencies[kind])} served, latency p50 {pct(kind, 0.50):.1f} ms, "
              f"p99 {pct(kind, 0.99):.1f} ms")
    print(f"slow client (a byte a second): answered {slow.get('status')} after {slow.get('seconds', 0):.1f} s")
    print(f"oversize bodies (> {args.max_body} B): {len(abuse['oversize'])} sent, statuses "
          f"{sorted(set(map(str, abuse['oversize'])))}; {abuse['disconnects']} clients disconnected mid-reply")
    for f in failures[:10]:
        print("  failed:", f)
    ok = not failures and slow.get("status") == "408" and oversize_ok
    raise SystemExit(0 if ok else 1)


if __name__ == "__main__":
    main()
