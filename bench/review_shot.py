"""Headless Chromium on the review page: the driver the browser test uses, and the documentation screenshot.

    python -m bench.review_shot PROGRAMME --subs FILE -o docs/review.png [--width 1280 --height 900]

input:  Debian's ``chromium`` and ``chromium-driver`` (``make browser``
        installs them) and Selenium (the ``dev`` extras);
output: ``chromium_driver()``, a Selenium WebDriver on a fresh profile,
        offline; the command serves the review page on a free loopback port,
        waits until the cues, key pictures and preview are drawn, selects the
        first flagged word and saves a PNG of the window.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import threading
import time

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
#: flags that work on a headless server: no sandbox (root), no GPU, nothing reached over the network
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-dev-shm-usage", "--autoplay-policy=no-user-gesture-required")


def missing() -> str | None:
    """Why no headless Chromium can be driven here (None: it can)."""
    for path, pkg in ((CHROMIUM, "chromium"), (CHROMEDRIVER, "chromium-driver")):
        if not os.access(path, os.X_OK):
            return f"{path} is missing: run `make browser` (installs Debian's {pkg} as root)"
    import importlib.util
    if importlib.util.find_spec("selenium") is None:
        return "selenium is not installed: run `make setup` (the dev extras)"
    return None


class Browser:
    """A Selenium Chrome driver on a throw-away profile; a context manager."""

    def __init__(self, width: int = 1280, height: int = 900, scale: float = 1.0):
        why = missing()
        if why:
            raise RuntimeError(why)
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
        self.profile = tempfile.mkdtemp(prefix="cuecast-chromium-")
        opts = webdriver.ChromeOptions()
        opts.binary_location = CHROMIUM
        for f in FLAGS:
            opts.add_argument(f)
        opts.add_argument(f"--user-data-dir={self.profile}")
        opts.add_argument(f"--window-size={width},{height}")
        opts.add_argument(f"--force-device-scale-factor={scale}")
        self.driver = webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER), options=opts)
        self.driver.set_page_load_timeout(60)

    def __enter__(self):
        return self.driver

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        try:
            self.driver.quit()
        finally:
            shutil.rmtree(self.profile, ignore_errors=True)


def wait_for(fn, timeout_s: float = 60.0, what: str = "the page"):
    """Poll ``fn`` until it returns something true; TimeoutError naming ``what``."""
    end = time.monotonic() + timeout_s
    last = None
    while time.monotonic() < end:
        try:
            v = fn()
            if v:
                return v
        except Exception as e:  # the page is still changing under us
            last = e
        time.sleep(0.2)
    raise TimeoutError(f"waited {timeout_s:.0f} s for {what}" + (f" ({last})" if last else ""))


def images_loaded(driver) -> bool:
    return driver.execute_script(
        "const im=[...document.querySelectorAll('.key img')].filter(i=>i.getBoundingClientRect().top<innerHeight);"
        "return im.length>0 && im.every(i=>i.complete&&i.naturalWidth>0) && "
        "document.getElementById('preview').complete && document.getElementById('preview').naturalWidth>0;")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.review_shot", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("programme")
    ap.add_argument("--subs", required=True)
    ap.add_argument("--lexicon", help="the user lexicon (default: a temporary one, so nothing is written)")
    ap.add_argument("-o", "--output", required=True, help="the PNG to write")
    ap.add_argument("--width", type=int, default=1280)
    ap.add_argument("--height", type=int, default=1200)
    ap.add_argument("--zoom", type=float, default=1.0, help="device scale factor (2: the page at 200 %%)")
    args = ap.parse_args(argv)
    why = missing()
    if why:
        print(f"shoot: {why}", file=sys.stderr)
        return 2
    from cuecast.commands.review import renderer_callables
    from encoder.review import Programme, ReviewServer, ReviewSession
    tmp = tempfile.mkdtemp(prefix="cuecast-shoot-")
    lexicon = args.lexicon or os.path.join(tmp, "lexicon.tsv")
    audio = Programme.decode(args.programme)
    session = ReviewSession(args.programme, args.subs, lexicon, audio=audio)
    rk, rp = renderer_callables()
    server = ReviewServer(session, audio, rk, rp, port=0)
    server.drawing.warm_up()
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        with Browser(args.width, args.height, args.zoom) as d:
            d.get(server.url)
            wait_for(lambda: d.find_elements("css selector", ".word.flag"), what="the flagged words")
            w = d.find_elements("css selector", ".word.flag")[0]
            w.click()
            wait_for(lambda: images_loaded(d), 120, "the key pictures and the preview")
            wait_for(lambda: d.execute_script("return document.body.dataset.peaks === '1'"), what="the waveform")
            d.execute_script("window.scrollTo(0, 0); const l = document.getElementById('cues'), "
                             "c = document.querySelector('.cue.selected'); if (c) l.scrollTop = c.offsetTop - l.offsetTop;")
            time.sleep(1.0)
            d.save_screenshot(args.output)
    finally:
        server.shutdown()
        server.server_close()
        shutil.rmtree(tmp, ignore_errors=True)
    print(args.output)
    return 0


if __name__ == "__main__":
    sys.exit(main())
