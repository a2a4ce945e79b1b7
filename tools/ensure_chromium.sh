#!/bin/sh
# Debian's Chromium for the console's browser tests (src/ispace_console/test/test_browser.py).
# When /usr/bin/chromium is missing and we are root with apt-get, install the packages
# chromium and chromium-driver; otherwise say why not. Never fails the build: without
# Chromium the browser tests skip and name the apt line.
CHROMIUM=${ISPACE_CHROMIUM:-/usr/bin/chromium}
APT_LINE='apt-get install -y chromium chromium-driver'
[ -x "$CHROMIUM" ] && exit 0
if [ "$(id -u)" -eq 0 ] && command -v apt-get >/dev/null 2>&1; then
  echo "ensure_chromium: $CHROMIUM missing: $APT_LINE"
  if apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
      chromium chromium-driver; then
    exit 0
  fi
  echo "ensure_chromium: apt-get failed: the browser tests will skip"
elif command -v apt-get >/dev/null 2>&1; then
  echo "ensure_chromium: $CHROMIUM missing and not root: the browser tests will skip" \
       "(as root: $APT_LINE)"
else
  echo "ensure_chromium: $CHROMIUM missing and no apt-get: the browser tests will skip" \
       "(install Chromium, or set ISPACE_CHROMIUM to its path)"
fi
exit 0
