"""Screenshot of a Rerun recording in a headless Rerun viewer, for the docs:
``python scripts/rerun_screenshot.py RUN.rrd OUT.png [--step N]``.

Needs a graphics adapter; on a machine without a GPU, Mesa's software
Vulkan driver (Debian: ``apt-get install mesa-vulkan-drivers``) and
``WGPU_BACKEND=vulkan``."""

from __future__ import annotations

import argparse
import time

import rerun as rr


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("recording")
    parser.add_argument("out")
    parser.add_argument("--step", type=int, default=None, help="the step shown (default: the last)")
    parser.add_argument("--wait", type=float, default=8.0, help="seconds for the viewer to load and draw")
    args = parser.parse_args()
    viewer = rr.Viewer.spawn(headless=True, hide_welcome_screen=True, extra_args=["--window-size", "1600x900"])
    try:
        viewer.open(args.recording)
        time.sleep(args.wait)
        if args.step is not None:
            viewer.set_time("step", sequence=args.step, play_state="paused")
        else:
            viewer.set_time("step", play_state="following")
        time.sleep(args.wait)
        viewer.save_screenshot(args.out)
    finally:
        viewer.quit()


if __name__ == "__main__":
    main()
