"""Screenshots of the served web viewer, taken with a headless Chromium (the pictures in docs/viewer.md).

    python -P -m sgim_repro.viewers.screenshots [--out docs/screenshots] [--runs RUN_A RUN_B] [--movements 10000]

Each picture is of ``sgim-repro view ... --serve`` as a user gets it (the command is started as a
subprocess on free loopback ports and stopped with SIGTERM afterwards), opened in Chromium at 1600 x 1000:

* ``whole-run.png``: one run, the default layout, the time cursor at the end: the whole learning curve;
* ``interest.png``: the interest heat map and the regions pane, cropped from the same picture;
* ``animation.png``: the ``animation`` timeline (``--timeline animation``, which opens the animation tab) and
  the cursor put mid-movement in a mimicry episode (teacher 3's mirrored body beside the learner's attempt);
  ``animation-pane.png``: its animation pane;
* ``compare.png``: two runs (SGIM-ACTS and SAGG-RIAC, same seed) in the comparison tab.

Needs Playwright (``pip install playwright``) and a Chromium it may drive: the system one
(``apt-get install -y chromium``; Playwright's own download is not needed) or ``--browser PATH``.
Without them it prints why it is skipping and exits 0. The viewer draws with WebGL in software
(SwiftShader), so each page takes a while: a page is taken once two pictures 4 s apart are identical.
Without ``--runs`` it makes the two runs first (``sgim-repro run``, into ``--work``).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

VIEWPORT = {"width": 1600, "height": 1000}
BROWSER_ARGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist"]
#: the row of the collapsed time panel (1600 x 1000 page), and its play button
TIME_ROW = 986
PLAY_BUTTON = (27, TIME_ROW)
#: where the mouse waits while a picture is taken (the empty middle of the top bar: no tooltip)
RESTING = (1150, 15)
#: the interest heat map and regions panes in the default layout (left, top, right, bottom)
INTEREST_PANES = (1165, 62, 1600, 845)
#: the animation pane of the animation tab (left, top, right, bottom)
ANIMATION_PANE = (0, 62, 888, 972)
#: milliseconds Playwright waits for a picture (the software rasteriser on a busy machine is slow)
PAGE_TIMEOUT = 180_000


class Skip(Exception):
    """What is missing to take screenshots."""


def find_browser(explicit: str | None) -> str:
    """A Chromium executable: ``explicit`` (only it, when given), else $SGIM_REPRO_CHROMIUM or chromium on PATH."""
    cands = (
        [explicit]
        if explicit
        else [os.environ.get("SGIM_REPRO_CHROMIUM"), "chromium", "chromium-browser", "google-chrome"]
    )
    for cand in cands:
        if cand and (path := shutil.which(cand) or (cand if Path(cand).is_file() else None)):
            return path
    where = f"--browser {explicit} does not exist" if explicit else "no Chromium on PATH"
    raise Skip(f"{where} (install Debian's with `apt-get install -y chromium`, or pass --browser PATH)")


def cli(*args: str) -> list[str]:
    """The sgim-repro CLI of this interpreter (-P: never the checkout's folder shadowing the package)."""
    return [sys.executable, "-P", "-c", "from sgim_repro.cli.app import main; main()", *args]


class Served:
    """``sgim-repro view ... --serve`` on free loopback ports, as a context manager; ``url`` is the page."""

    def __init__(self, *args: str, timeout: float = 300.0) -> None:
        self.args, self.timeout = args, timeout

    def __enter__(self) -> Served:
        self.proc = subprocess.Popen(
            cli("view", *self.args, "--serve", "--port", "0", "--web-port", "0"),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        deadline = time.monotonic() + self.timeout
        self.lines: list[str] = []
        while time.monotonic() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                raise RuntimeError(f"sgim-repro view exited: {''.join(self.lines)[-500:]}")
            self.lines.append(line)
            if m := re.search(r"open (http://\S+)", line):
                self.url = m.group(1)
                return self
        raise RuntimeError("sgim-repro view did not start serving in time")

    def __exit__(self, *exc) -> None:
        self.proc.send_signal(signal.SIGTERM)
        try:
            out, _ = self.proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, _ = self.proc.communicate()
        if "stopped the rerun server" not in out:
            print(f"warning: the view did not report stopping its server: {out[-300:]}", file=sys.stderr)


def welcome(page) -> bool:
    """Whether the viewer still shows its welcome screen (no recording yet: the sources panel is open on
    its highlighted "Welcome to rerun" entry; the default blueprint collapses that panel)."""
    import io

    from PIL import Image

    im = Image.open(io.BytesIO(page.screenshot(clip={"x": 40, "y": 70, "width": 20, "height": 10})))
    r, _, b = im.convert("RGB").getpixel((10, 5))
    return b > 180 and r < 100


def settle(page, *, least: float = 12.0, most: float = 300.0, every: float = 4.0) -> bytes:
    """Wait for a recording, then until the page stops changing (two pictures ``every`` s apart identical);
    return the last picture."""
    time.sleep(least)
    deadline = time.monotonic() + most
    while welcome(page) and time.monotonic() < deadline:
        time.sleep(every)
    last = page.screenshot()
    while time.monotonic() < deadline:
        time.sleep(every)
        now = page.screenshot()
        if now == last:
            return now
        last = now
    return last


def click(page, x: float, y: float) -> None:
    """A click egui notices (it misses a press and release in the same frame)."""
    page.mouse.move(x, y)
    time.sleep(0.3)
    page.mouse.down()
    time.sleep(0.15)
    page.mouse.up()
    time.sleep(0.8)


def playing(page) -> bool:
    """Whether the play button is lit (blue): the time cursor moves."""
    import io

    from PIL import Image

    im = Image.open(io.BytesIO(page.screenshot(clip={"x": 12, "y": PLAY_BUTTON[1] - 4, "width": 30, "height": 8})))
    r, _, b = im.convert("RGB").getpixel((6, 4))
    return b > 180 and r < 100


def pause(page, tries: int = 4) -> None:
    """Stop the time cursor (the play button toggles)."""
    for _ in range(tries):
        if not playing(page):
            return
        click(page, *PLAY_BUTTON)
        time.sleep(0.5)
    raise RuntimeError("could not pause the viewer")


def crop(png: bytes, box: tuple[int, int, int, int], out: Path) -> None:
    """Save the ``box`` part of a page picture."""
    import io

    from PIL import Image

    Image.open(io.BytesIO(png)).crop(box).save(out, optimize=True)


def time_bar(png: bytes, y: int = TIME_ROW) -> tuple[int, int]:
    """The x extent of the time bar of the collapsed time panel: the long dark run of pixels on row ``y``."""
    import io

    from PIL import Image

    im = Image.open(io.BytesIO(png)).convert("L")
    row = [im.getpixel((x, y)) for x in range(im.width)]
    best, start = (0, 0), None
    for x, v in enumerate([*row, 255]):
        if v < 110 and start is None:
            start = x
        elif v >= 110 and start is not None:
            if x - start > best[1] - best[0]:
                best = (start, x)
            start = None
    if best[1] - best[0] < 200:
        raise RuntimeError("the time bar was not found on the page")
    return best


def mimicry_episode(run: Path) -> tuple[int, float, float]:
    """(episode, seconds into its first animated movement, the end of the animation): the first mimicry episode of teacher 3 from
    mid-run (else any teacher's, else any), and 40% of the way to the release, when the arm is in motion."""
    from sgim_repro.archive.reader import read_archive
    from sgim_repro.archive.verify import archive_path
    from sgim_repro.viewers.animation import Animator

    arc = read_archive(archive_path(run))
    events = arc.events()
    budget = next(e for e in events if type(e).__name__ == "RunFinished").movements
    decisions = [e for e in events if type(e).__name__ == "Decision" and e.movements_before >= budget // 2]
    for want in ("mimicry-3", "mimicry", ""):
        chosen = [d for d in decisions if d.strategy.startswith(want)]
        if chosen:
            break
    episode = chosen[0].episode
    # lay the episode out as the viewer does, to know when its arm moves
    from sgim_repro.viewers.blueprint import RunView  # noqa: F401 - the same package as the sink
    from sgim_repro.viewers.rerun_sink import RerunSink

    class _NoRecording:
        def send_columns(self, *a, **k) -> None:
            pass

        def disconnect(self) -> None:
            pass

    from sgim_repro.archive.trust import world_of_record
    from sgim_repro.archive.verify import config_of

    world = world_of_record(config_of(arc)[0], where=str(arc.path))  # a built-in world only: a record runs no code
    sink = RerunSink(_NoRecording(), world, trace="none", animate=str(episode))
    for e in events:
        sink.emit(e)
    sink.close()
    assert isinstance(sink.animator, Animator) and sink.animator.segments
    seg = sink.animator.segments[0]
    release = float(seg.learner.ball_times[seg.learner.release]) if len(seg.learner.ball_times) else seg.end
    return episode, 0.4 * release, sink.animator.segments[-1].end


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/screenshots"))
    ap.add_argument("--runs", type=Path, nargs=2, metavar=("SGIM_ACTS", "SAGG_RIAC"), help="two run directories")
    ap.add_argument("--movements", type=int, default=10_000, help="budget of the runs made without --runs")
    ap.add_argument("--work", type=Path, default=Path(tempfile.gettempdir()) / "sgim-repro-screenshots")
    ap.add_argument("--browser", help="a Chromium executable (default: chromium on PATH)")
    args = ap.parse_args()
    try:
        browser = find_browser(args.browser)
        try:
            from playwright.sync_api import sync_playwright
        except ImportError:
            raise Skip("Playwright is not installed (pip install playwright; it drives the system Chromium)") from None
        try:
            import PIL  # noqa: F401 - matplotlib brings Pillow
        except ImportError:
            raise Skip("Pillow is not installed (pip install pillow)") from None
    except Skip as why:
        print(f"skipped: {why}", file=sys.stderr)
        return 0

    if args.runs:
        run_a, run_b = args.runs
    else:
        from sgim_repro.experiment import RunConfig
        from sgim_repro.run_dirs import run_dir_name

        run_a, run_b = (
            args.work / run_dir_name(RunConfig(algorithm=a, movements=args.movements), 0)
            for a in ("sgim-acts", "sagg-riac")
        )
        if not (run_a.is_dir() and run_b.is_dir()):
            print(f"making the runs in {args.work} ...", file=sys.stderr)
            subprocess.run(
                cli(
                    "run",
                    "-a",
                    "sgim-acts",
                    "-a",
                    "sagg-riac",
                    "--movements",
                    str(args.movements),
                    "--out",
                    str(args.work),
                    "-q",
                    "--force",
                ),
                check=True,
            )
    args.out.mkdir(parents=True, exist_ok=True)
    episode, into, seg_end = mimicry_episode(run_a)

    with sync_playwright() as pw:
        chrome = pw.chromium.launch(executable_path=browser, args=BROWSER_ARGS)
        try:
            with Served(str(run_a)) as srv:
                page = chrome.new_page(viewport=VIEWPORT)
                page.set_default_timeout(PAGE_TIMEOUT)
                page.goto(srv.url)
                whole = settle(page)
                (args.out / "whole-run.png").write_bytes(whole)
                page.close()
            crop(whole, INTEREST_PANES, args.out / "interest.png")
            with Served(str(run_a), "--animate", str(episode), "--trace", "none", "--timeline", "animation") as srv:
                page = chrome.new_page(viewport=VIEWPORT)
                page.set_default_timeout(PAGE_TIMEOUT)
                page.goto(srv.url)
                settle(page)
                pause(page)
                x0, x1 = time_bar(page.screenshot())
                click(page, x0 + (x1 - x0) * into / seg_end, TIME_ROW)
                pause(page)
                page.mouse.move(*RESTING)
                moving = settle(page, least=3.0)
                (args.out / "animation.png").write_bytes(moving)
                page.close()
            crop(moving, ANIMATION_PANE, args.out / "animation-pane.png")
            with Served(str(run_a), str(run_b)) as srv:
                page = chrome.new_page(viewport=VIEWPORT)
                page.set_default_timeout(PAGE_TIMEOUT)
                page.goto(srv.url)
                (args.out / "compare.png").write_bytes(settle(page))
                page.close()
        finally:
            chrome.close()
    for name in ("whole-run", "interest", "animation", "animation-pane", "compare"):
        print(args.out / f"{name}.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
