"""The README's console screenshot (docs/console.png) from a real run of the loop.

Runs ``live_loop`` on a world with some link delay, the console's node and server on a free
port, opens the page in Debian's Chromium (headless, through Playwright), clicks each
robot's world goal on the view as an operator would, waits while they drive and saves the
page. Usage::

    .venv/bin/python tools/console_screenshot.py [--world crossing] [--out docs/console.png]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

CHROMIUM = os.environ.get('ISPACE_CHROMIUM', '/usr/bin/chromium')
ARGS = ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
        '--disable-background-networking', '--disable-component-update', '--disable-sync']


def main() -> int:
    """Take the screenshot; exit status 0 when saved."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--world', default='crossing', help='world to run (default crossing)')
    parser.add_argument('--out', type=Path, default=Path('docs/console.png'))
    parser.add_argument('--drive', type=float, default=3.5,
                        help='seconds the robots drive before the picture (default 3.5)')
    args = parser.parse_args()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
    from ispace_bringup.config import RunConfig
    from ispace_bringup.live import live_loop
    from ispace_console.cli import attach_console
    from ispace_console.server import ServerThread
    from playwright.sync_api import sync_playwright

    loop = live_loop(RunConfig(world=args.world, uplink_delay=0.2, downlink_delay=0.1,
                               jitter=0.02, loss=0.02))
    web = ServerThread(attach_console(loop).server.app(), port=0)
    loop.start()
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            page = browser.new_page(viewport={'width': 1280, 'height': 760})
            page.goto(web.url)
            page.wait_for_function('window.ispace.firstPaintMs !== null', timeout=10_000)
            page.wait_for_function('window.ispace.framesPainted > 10', timeout=20_000)
            w, h = loop.world.width, loop.world.height
            for spec in loop.world.robots:
                page.select_option('#robot', spec.id)
                box = page.locator('#view').bounding_box()
                gx, gy = spec.goal
                page.mouse.click(box['x'] + gx / w * box['width'],
                                 box['y'] + (1 - gy / h) * box['height'])
                page.wait_for_selector('#message.ok, #message.refused', timeout=5_000)
            page.select_option('#robot', loop.robots[0])
            time.sleep(args.drive)  # the robots drive: what the picture shows
            box = page.locator('#view').bounding_box()
            page.mouse.move(box['x'] + 0.55 * box['width'], box['y'] + 0.3 * box['height'])
            page.wait_for_timeout(300)
            args.out.parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=args.out)
            browser.close()
    finally:
        web.close()
        loop.close()
    print(f'saved {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
