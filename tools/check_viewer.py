#!/usr/bin/env python3
"""Render a recording in headless Chromium through ``nfsim view --web`` and check what shows.

    python tools/check_viewer.py [--rrd FILE.rrd] [--out DIR] [--timeout S] [--chromium PATH]
    python tools/check_viewer.py --layout multi_bs     # a UE past 3 sites (nfsim simulate --sites 3 ...)

Not part of the test suite: CI machines have no Chromium (``apt-get install chromium`` on Debian).
Steps, each timed in the report:

1. record a one-UE run, ``nfsim simulate --scheme adaptive --r0 25 --seed 1 --duration 0.5
   --record DIR/run.rrd`` (or take ``--rrd``);
2. serve it with ``nfsim view --web --port 0 --renderer webgl --no-open`` and read the URL it prints;
3. list the TCP sockets nfsim and its rerun child listen on (psutil, and ``ss -ltnp`` where
   present): every one must be on 127.0.0.1;
4. load the URL in ``chromium --headless=new`` with the web viewer's WebGL renderer on SwiftShader
   (``--use-angle=swiftshader``; Chromium 150 refuses ``--use-gl=swiftshader``, and the WebGPU
   renderer crashes under software rendering), driven over ``--remote-debugging-pipe`` with the
   DevTools protocol (standard library only);
5. take a screenshot every few seconds until the scene, the three time series and the event log
   show, or ``--timeout``; save the last as ``DIR/viewer.png``.

What "shows" means: the viewer draws on a canvas, so each panel is judged by its pixels in the
region the default blueprint of ``nfsim/recording.py`` gives it (the scene on the upper left, the
gain / SNR / T_c series stacked on the upper right, the log across the bottom): the scene needs
the track's blue, the search circle's yellow, the UE's green and the beam focus's red; each series
its line colour (set by the blueprint); the log several lines of text. Exit status 0 when all
show and every socket is on 127.0.0.1, else 1. Look at the screenshot too.
"""

from __future__ import annotations

import argparse
import base64
import itertools
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from urllib.parse import parse_qs, urlparse

import numpy as np
import psutil

ROOT = Path(__file__).resolve().parents[1]
SIZE = (1600, 1000)
# colours of the recording (nfsim/recording.py) and of the series lines its blueprint sets
SCENE_COLOURS = {"track": (90, 160, 255), "search circle": (250, 200, 40), "UE": (40, 200, 80),
                 "beam focus": (255, 80, 60)}
SERIES_COLOURS = {"gain": (31, 119, 180), "kappa": (214, 39, 40), "SNR": (44, 160, 44), "T_c": (255, 127, 14)}
# where the default blueprint puts each panel, as fractions of the page (x0, y0, x1, y1), with margins
REGIONS = {"scene": (0.01, 0.06, 0.49, 0.70), "gain": (0.51, 0.05, 0.99, 0.26), "SNR": (0.51, 0.28, 0.99, 0.48),
           "T_c": (0.51, 0.50, 0.99, 0.70), "events": (0.01, 0.74, 0.99, 0.95)}


class DevTools:
    """Chromium's DevTools protocol over ``--remote-debugging-pipe``: JSON messages ending in NUL on fds 3 and 4."""

    def __init__(self, exe: str, profile: Path, log) -> None:
        to_child, self._w = os.pipe()
        self._r, from_child = os.pipe()

        def pipes():  # in the child: its fd 3 reads our commands, its fd 4 carries the replies
            r, w = os.dup(to_child), os.dup(from_child)  # away from 3 and 4 first: the pipes may sit there
            os.dup2(r, 3)
            os.dup2(w, 4)

        flags = ["--headless=new", "--remote-debugging-pipe", "--use-gl=angle", "--use-angle=swiftshader",
                 "--enable-unsafe-swiftshader", f"--window-size={SIZE[0]},{SIZE[1]}", f"--user-data-dir={profile}",
                 "--no-first-run", "--no-default-browser-check", "--hide-scrollbars", "--mute-audio"]
        if hasattr(os, "geteuid") and os.geteuid() == 0:
            flags.append("--no-sandbox")  # Chromium refuses to run as root with its sandbox
        self.proc = subprocess.Popen([exe, *flags, "about:blank"], stdin=subprocess.DEVNULL, stdout=log, stderr=log,
                                     preexec_fn=pipes, close_fds=False)
        os.close(to_child)
        os.close(from_child)
        self._ids = itertools.count(1)
        self._buf = b""

    def call(self, method: str, session: str | None = None, **params):
        """Send one command and wait for its reply (events in between are dropped)."""
        i = next(self._ids)
        msg = {"id": i, "method": method, "params": params, **({"sessionId": session} if session else {})}
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        while True:
            while b"\0" not in self._buf:
                chunk = os.read(self._r, 1 << 20)
                if not chunk:
                    raise RuntimeError(f"chromium closed the DevTools pipe during {method}")
                self._buf += chunk
            raw, self._buf = self._buf.split(b"\0", 1)
            reply = json.loads(raw)
            if reply.get("id") == i:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply["result"]

    def close(self) -> None:
        try:
            self.call("Browser.close")
            self.proc.wait(timeout=20)
        except Exception:
            self.proc.kill()
            self.proc.wait()
        os.close(self._w)
        os.close(self._r)


def _near(img: np.ndarray, colour, tol: int = 40) -> np.ndarray:
    return (np.abs(img[..., :3].astype(int) - np.asarray(colour)) <= tol).all(axis=-1)


def _crop(img: np.ndarray, region) -> np.ndarray:
    h, w = img.shape[:2]
    x0, y0, x1, y1 = region
    return img[int(y0 * h):int(y1 * h), int(x0 * w):int(x1 * w)]


def _text_lines(img: np.ndarray) -> int:
    """Rows of text in a panel: runs of pixel rows holding many pixels far from the panel's background."""
    flat = img[..., :3].reshape(-1, 3)
    values, counts = np.unique(flat, axis=0, return_counts=True)
    background = values[counts.argmax()].astype(int)
    ink = (np.abs(img[..., :3].astype(int) - background).sum(axis=-1) > 150).sum(axis=1) >= 20
    return int(np.count_nonzero(ink[1:] & ~ink[:-1]) + ink[0])


# a several-site run's recording (RerunRecorder.record_multi_bs): the same grid of panels, its own colours
MULTI_BS_SCENE = {"track": (90, 160, 255), "UE": (40, 200, 80), "beam focus": (255, 80, 60),
                  "site 0": (31, 119, 180), "site 1": (255, 127, 14)}
MULTI_BS_SERIES = {"gain": ((31, 119, 180),), "SNR": ((44, 160, 44), (150, 150, 150)), "serving": ((214, 39, 40),)}
MULTI_BS_COMMAND = ["simulate", "--sites", "3", "--spacing", "20", "--handover", "sensing", "--scheme", "predictive",
                    "--speed", "20", "--seed", "1"]


def judge_multi_bs(png: Path) -> dict:
    """What of a several-site recording's layout shows: the street (track, UE, beam, two sites' arrays), the gain,
    the two SNR series, the serving site, and the handover log."""
    from PIL import Image

    img = np.asarray(Image.open(png).convert("RGB"))
    scene = _crop(img, REGIONS["scene"])
    found = {"scene": {name: int(_near(scene, c).sum()) for name, c in MULTI_BS_SCENE.items()}}
    for panel, region in (("gain", "gain"), ("SNR", "SNR"), ("serving", "T_c")):
        found[panel] = {f"{panel} {i}": int(_near(_crop(img, REGIONS[region]), c).sum())
                        for i, c in enumerate(MULTI_BS_SERIES[panel])}
    found["events"] = {"text lines": _text_lines(_crop(img, REGIONS["events"]))}
    # the serving site is a step on a grid line for most of the run: a thin line, few pixels of its own colour
    need = {"track": 50, "UE": 8, "beam focus": 8, "site 0": 4, "site 1": 4, "serving 0": 20, "text lines": 2}
    return {panel: {"visible": all(n >= need.get(k, 100) for k, n in counts.items()), **counts}
            for panel, counts in found.items()}


def judge(png: Path) -> dict:
    """What of the default layout shows in a screenshot: per panel, the counts behind the verdict."""
    from PIL import Image

    img = np.asarray(Image.open(png).convert("RGB"))
    scene = _crop(img, REGIONS["scene"])
    found = {"scene": {name: int(_near(scene, c).sum()) for name, c in SCENE_COLOURS.items()}}
    found["gain"] = {k: int(_near(_crop(img, REGIONS["gain"]), SERIES_COLOURS[k]).sum()) for k in ("gain", "kappa")}
    found["SNR"] = {"SNR": int(_near(_crop(img, REGIONS["SNR"]), SERIES_COLOURS["SNR"]).sum())}
    found["T_c"] = {"T_c": int(_near(_crop(img, REGIONS["T_c"]), SERIES_COLOURS["T_c"]).sum())}
    found["events"] = {"text lines": _text_lines(_crop(img, REGIONS["events"]))}
    # pixels of each colour (text lines for the log); the two markers are small and may overlap
    need = {"track": 50, "search circle": 50, "UE": 8, "beam focus": 8, "gain": 150, "kappa": 150, "SNR": 150,
            "T_c": 100, "text lines": 4}
    return {panel: {"visible": all(n >= need[k] for k, n in counts.items()), **counts}
            for panel, counts in found.items()}


def _listening(pids) -> list[tuple[int, str, int]]:
    out = []
    for pid in pids:
        try:
            conns = psutil.Process(pid).net_connections(kind="inet")
        except psutil.NoSuchProcess:
            continue
        out += [(pid, c.laddr.ip, c.laddr.port) for c in conns if c.status == psutil.CONN_LISTEN]
    return sorted(out)


def _ss(pids) -> list[str]:
    if not shutil.which("ss"):
        return []
    text = subprocess.run(["ss", "-ltnp"], capture_output=True, text=True, timeout=10).stdout
    return [ln.split() for ln in text.splitlines() if any(f"pid={p}," in ln for p in pids)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rrd", type=Path, help="a recording to show (default: record the one-UE run)")
    ap.add_argument("--out", type=Path, default=None, help="folder for run.rrd, viewer.png, report.json")
    ap.add_argument("--timeout", type=float, default=240.0, help="seconds to wait for the panels to show")
    ap.add_argument("--layout", choices=("run", "multi_bs"), default="run",
                    help="the recording's layout: one link (default) or a UE past several sites")
    ap.add_argument("--chromium", default=shutil.which("chromium") or shutil.which("chromium-browser"),
                    help="the Chromium binary")
    args = ap.parse_args(argv)
    if not args.chromium:
        print("check_viewer: no chromium found (apt-get install chromium, or --chromium PATH)", file=sys.stderr)
        return 2
    out = args.out or Path(tempfile.mkdtemp(prefix="nfsim-check-viewer-"))
    out.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "CI": os.environ.get("CI") or "1",
           "PYTHONPATH": os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    env.pop("DISPLAY", None)
    env.pop("WAYLAND_DISPLAY", None)
    report: dict = {"times_s": {}}
    t0 = time.perf_counter()

    rrd = args.rrd
    if rrd is None:
        rrd = out / "run.rrd"
        run = (MULTI_BS_COMMAND if args.layout == "multi_bs" else
               ["simulate", "--scheme", "adaptive", "--r0", "25", "--seed", "1", "--duration", "0.5"])
        cmd = [sys.executable, "-m", "nfsim.cli", *run, "--record", str(rrd)]
        subprocess.run(cmd, cwd=ROOT, env=env, check=True, stdout=subprocess.DEVNULL, timeout=600)
        report["times_s"]["record"] = round(time.perf_counter() - t0, 1)
    report["rrd"] = str(rrd)

    t1 = time.perf_counter()
    view = subprocess.Popen([sys.executable, "-m", "nfsim.cli", "view", "--web", "--port", "0", "--renderer", "webgl",
                             "--no-open", str(rrd)], cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    browser = None
    try:
        url = None
        while url is None:
            line = view.stdout.readline()
            if not line:
                print(f"check_viewer: nfsim view ended: {view.stderr.read().strip()}", file=sys.stderr)
                return 1
            if line.strip().startswith("http://"):
                url = line.strip()
        report["times_s"]["serve"] = round(time.perf_counter() - t1, 1)
        report["url"] = url
        pids = [view.pid, *(c.pid for c in psutil.Process(view.pid).children(recursive=True))]
        report["listening"] = [f"{ip}:{port} ({psutil.Process(pid).name()})" for pid, ip, port in _listening(pids)]
        report["ss"] = [" ".join(fields[3:4] + fields[5:]) for fields in _ss(pids)]
        report["loopback_only"] = bool(report["listening"]) and all(
            a.startswith("127.0.0.1:") for a in report["listening"])
        data_url = parse_qs(urlparse(url).query)["url"][0]
        report["data_url"] = data_url

        t2 = time.perf_counter()
        browser = DevTools(args.chromium, out / "chromium-profile", open(out / "chromium.log", "wb"))
        target = browser.call("Target.createTarget", url="about:blank")["targetId"]
        session = browser.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
        browser.call("Emulation.setDeviceMetricsOverride", session=session, width=SIZE[0], height=SIZE[1],
                     deviceScaleFactor=1, mobile=False)
        browser.call("Page.navigate", session=session, url=url)
        png = out / "viewer.png"
        report["shots"] = []  # (seconds since the page was asked for, the panels that showed)
        while True:
            time.sleep(4)
            shot = browser.call("Page.captureScreenshot", session=session, format="png")["data"]
            png.write_bytes(base64.b64decode(shot))
            verdict = (judge_multi_bs if args.layout == "multi_bs" else judge)(png)
            elapsed = time.perf_counter() - t2
            report["shots"].append((round(elapsed, 1), [k for k, v in verdict.items() if v["visible"]]))
            if all(p["visible"] for p in verdict.values()) or elapsed > args.timeout:
                break
        report["times_s"]["render"] = round(elapsed, 1)
        report["panels"] = verdict
        report["screenshot"] = str(png)
    finally:
        if browser is not None:
            browser.close()
        if view.poll() is None:
            view.send_signal(signal.SIGINT)  # as Ctrl-C: nfsim stops its rerun child
            try:
                view.wait(timeout=20)
            except subprocess.TimeoutExpired:
                view.kill()
                view.wait()
    report["view_exit_status"] = view.returncode
    report["times_s"]["total"] = round(time.perf_counter() - t0, 1)
    (out / "report.json").write_text(json.dumps(report, indent=2) + "\n")

    ok = report["loopback_only"] and all(p["visible"] for p in report["panels"].values())
    print(f"listening: {', '.join(report['listening'])} -> {'127.0.0.1 only' if report['loopback_only'] else 'NOT loopback only'}")
    for line in report["ss"]:
        print(f"  ss: {line}")
    for panel, v in report["panels"].items():
        counts = ", ".join(f"{k} {n}" for k, n in v.items() if k != "visible")
        print(f"{panel:<7} {'visible' if v['visible'] else 'NOT visible'} ({counts})")
    print("screenshots at " + "; ".join(f"{t} s: {', '.join(p) or 'nothing yet'}" for t, p in report["shots"]))
    print(f"times: {', '.join(f'{k} {v} s' for k, v in report['times_s'].items())}; nfsim view exited "
          f"{report['view_exit_status']}")
    print(f"screenshot: {report['screenshot']}; report: {out / 'report.json'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
