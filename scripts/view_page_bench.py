#!/usr/bin/env python3
"""The live view measured in a real browser: opens URL in headless Chromium,
waits until the page draws the live flock, resets the page's own counters
(flockView.resetStats()), waits SECONDS, then reads flockView.stats() through
the DevTools protocol (Runtime.evaluate) together with the renderer's main
thread busy time (Performance.getMetrics: TaskDuration). Prints one JSON
object. Only the standard library (a minimal websocket client for CDP).

    view_page_bench.py URL [--seconds S] [--warmup W] [--profile DIR]
"""
import argparse
import base64
import json
import os
import socket
import struct
import subprocess
import sys
import time
import urllib.request


class WebSocket:
    """Just enough of RFC 6455 for the DevTools protocol (text frames)."""

    def __init__(self, url):
        assert url.startswith("ws://"), url
        host_port, _, path = url[5:].partition("/")
        host, _, port = host_port.partition(":")
        self.sock = socket.create_connection((host, int(port or 80)), timeout=60)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall(
            (
                f"GET /{path} HTTP/1.1\r\nHost: {host_port}\r\nUpgrade: websocket\r\n"
                f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                "Sec-WebSocket-Version: 13\r\n\r\n"
            ).encode()
        )
        head = b""
        while b"\r\n\r\n" not in head:
            chunk = self.sock.recv(1)
            if not chunk:
                raise ConnectionError("the DevTools socket closed during the handshake")
            head += chunk
        if b" 101 " not in head.split(b"\r\n", 1)[0]:
            raise ConnectionError(head.decode(errors="replace"))
        self.next_id = 1

    def _exact(self, n):
        out = b""
        while len(out) < n:
            chunk = self.sock.recv(n - len(out))
            if not chunk:
                raise ConnectionError("the DevTools socket closed")
            out += chunk
        return out

    def send(self, text):
        data = text.encode()
        head = bytes([0x81])
        n = len(data)
        if n < 126:
            head += bytes([0x80 | n])
        elif n < 65536:
            head += bytes([0x80 | 126]) + struct.pack(">H", n)
        else:
            head += bytes([0x80 | 127]) + struct.pack(">Q", n)
        mask = os.urandom(4)
        body = bytes(b ^ mask[i % 4] for i, b in enumerate(data))
        self.sock.sendall(head + mask + body)

    def recv(self):
        message = b""
        while True:
            b0, b1 = self._exact(2)
            n = b1 & 0x7F
            if n == 126:
                n = struct.unpack(">H", self._exact(2))[0]
            elif n == 127:
                n = struct.unpack(">Q", self._exact(8))[0]
            mask = self._exact(4) if b1 & 0x80 else None
            data = self._exact(n)
            if mask:
                data = bytes(b ^ mask[i % 4] for i, b in enumerate(data))
            opcode = b0 & 0x0F
            if opcode == 8:
                raise ConnectionError("the DevTools socket was closed")
            if opcode in (1, 0):
                message += data
                if b0 & 0x80:
                    return message.decode()

    def call(self, method, params=None):
        i = self.next_id
        self.next_id += 1
        self.send(json.dumps({"id": i, "method": method, "params": params or {}}))
        while True:
            m = json.loads(self.recv())
            if m.get("id") == i:
                if "error" in m:
                    raise RuntimeError(f"{method}: {m['error']}")
                return m["result"]

    def eval(self, expr):
        r = self.call("Runtime.evaluate", {"expression": expr, "returnByValue": True})
        if "exceptionDetails" in r:
            return None
        return r["result"].get("value")


def launch(url, profile, size):
    os.makedirs(profile, exist_ok=True)
    port_file = os.path.join(profile, "DevToolsActivePort")
    if os.path.exists(port_file):
        os.remove(port_file)
    proc = subprocess.Popen(
        [
            "chromium", "--headless=new", "--no-sandbox", "--disable-gpu",
            "--disable-dev-shm-usage", "--no-first-run", "--disable-extensions",
            f"--window-size={size}", "--remote-debugging-port=0",
            f"--user-data-dir={profile}", url,
        ],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    end = time.time() + 60
    port = None
    while time.time() < end and port is None:
        try:
            port = int(open(port_file).readline().strip())
        except (OSError, ValueError):
            time.sleep(0.2)
    if port is None:
        proc.kill()
        sys.exit("chromium did not open its DevTools port")
    while time.time() < end:
        try:
            targets = json.load(urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=5))
            pages = [t for t in targets if t.get("type") == "page"]
            if pages:
                return proc, WebSocket(pages[0]["webSocketDebuggerUrl"])
        except OSError:
            pass
        time.sleep(0.2)
    proc.kill()
    sys.exit("no page target in chromium")


def busy(ws):
    m = {x["name"]: x["value"] for x in ws.call("Performance.getMetrics")["metrics"]}
    return m.get("TaskDuration", 0.0), m.get("ScriptDuration", 0.0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("url")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--warmup", type=float, default=3.0)
    ap.add_argument("--profile", default="/tmp/view-page-bench-chromium")
    ap.add_argument("--size", default="1280,800")
    ap.add_argument("--min-robots", type=int, default=1)
    a = ap.parse_args()
    proc, ws = launch(a.url, a.profile, a.size)
    try:
        ws.call("Performance.enable")
        end = time.time() + 120
        state = None
        while time.time() < end:
            state = ws.eval("flockView.state()")
            if state and state["status"] == "live" and len(state["robots"]) >= a.min_robots:
                break
            time.sleep(0.3)
        else:
            sys.exit(f"the page did not draw the live flock within 120 s: {state}")
        time.sleep(a.warmup)
        ws.eval("flockView.resetStats()")
        task0, script0 = busy(ws)
        t0 = time.time()
        time.sleep(a.seconds)
        stats = ws.eval("flockView.stats()")
        task1, script1 = busy(ws)
        wall = time.time() - t0
        stats["main_thread_busy"] = (task1 - task0) / wall
        stats["script_busy"] = (script1 - script0) / wall
        stats["status"] = ws.eval("flockView.state().status")
        print(json.dumps(stats))
    finally:
        proc.kill()
        proc.wait()


if __name__ == "__main__":
    main()
