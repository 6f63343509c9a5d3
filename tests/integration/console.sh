#!/usr/bin/env bash
# The clinician's console in a real browser (issue 15): headless Chromium from Debian driven by
# Debian's python3-selenium (console_browser.py) against a fresh `safetune serve` on
# 127.0.0.1:0. Before the browser, curl checks the console's headers: a strict CSP without
# inline script, nosniff, frame-ancestors 'none', / redirecting to /ui/, and the API's CORS
# closed (no Access-Control-Allow-Origin, preflights refused).
#
# Skips (77) only when chromium is not installed (a failure instead under
# SAFETUNE_REQUIRE_BROWSER=1, as .ci/run sets); chromium without chromedriver or without selenium
# is a failure (docker/install-deps.sh installs all three). Screenshots go to
# $SAFETUNE_UI_ARTIFACTS (ctest: build/release/test-artifacts/console), else a temp dir.
source "$(dirname "$0")/lib.sh" "$1"
HERE="$(cd "$(dirname "$0")" && pwd)"

if ! command -v chromium >/dev/null; then
  # .ci/run sets SAFETUNE_REQUIRE_BROWSER=1: CI installs chromium, so a skip there is a failure.
  [[ -z "${SAFETUNE_REQUIRE_BROWSER:-}" ]] || fail "chromium is not installed and SAFETUNE_REQUIRE_BROWSER is set"
  skip "chromium is not installed (docker/install-deps.sh installs chromium, chromium-driver, python3-selenium)"
fi
command -v chromedriver >/dev/null || fail "chromium is installed but chromedriver (chromium-driver) is not"
PY=""
for candidate in python3 /usr/bin/python3; do
  if command -v "$candidate" >/dev/null && "$candidate" -c 'import selenium' 2>/dev/null; then
    PY="$candidate"
    break
  fi
done
[[ -n "$PY" ]] || fail "python3-selenium is not importable by python3 or /usr/bin/python3"

start_server

# --- Serving and headers (no browser) -------------------------------------------------------
CSP="default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self'; connect-src 'self'; form-action 'none'; base-uri 'none'; frame-ancestors 'none'"
AUTH_TOKEN=""
req GET /
expect_status 302
expect_header Location /ui/
req GET /ui/
expect_status 200
expect_header Content-Type "text/html; charset=utf-8"
expect_header Content-Security-Policy "$CSP"
expect_header X-Content-Type-Options nosniff
expect_header X-Frame-Options DENY
grep -q '<script type="module" src="app.js"></script>' "$BODY" || fail "index.html does not load app.js as a module"
ok
# No inline script or style anywhere in the page (the CSP would refuse it anyway).
if grep -Eiq '<script>|<script [^>]*>[^<]|<style|\sstyle=|\son[a-z]+=' "$BODY"; then fail "inline script or style in index.html"; fi
ok
for asset in app.js api.js dom.js forms.js sessions.js session_page.js plot.js replays.js labels.js audit.js aircraft.js console.css icon.svg; do
  req GET "/ui/$asset"
  expect_status 200
  expect_header Content-Security-Policy "$CSP"
  expect_header X-Content-Type-Options nosniff
done
req GET /ui/app.js
expect_header Content-Type "text/javascript; charset=utf-8"
req GET /ui/no-such-asset.js
expect_error 404 not_found
req GET /ui/../v1/model-types "" --path-as-is
[[ "$STATUS" != 200 ]] || fail "a dot-segment target reached the API without a token"
ok
# API answers are data: they run nothing and cannot be framed.
req GET /healthz
expect_header Content-Security-Policy "default-src 'none'; frame-ancestors 'none'"
# CORS stays closed: another origin gets no Access-Control-Allow-Origin, and preflights fail.
AUTH_TOKEN="$TOKEN"
req GET /v1/model-types "" -H "Origin: http://evil.example"
expect_status 200
get_header Access-Control-Allow-Origin
expect_eq "$HV" "" "Access-Control-Allow-Origin for a foreign Origin"
req OPTIONS /v1/sessions "" -H "Origin: http://evil.example" -H "Access-Control-Request-Method: POST"
expect_status 405
get_header Access-Control-Allow-Origin
expect_eq "$HV" "" "Access-Control-Allow-Origin on a preflight"

# --- The browser ----------------------------------------------------------------------------
ARTIFACTS="${SAFETUNE_UI_ARTIFACTS:-$WORK/artifacts}"
mkdir -p "$ARTIFACTS"
SAFETUNE_TEST_TOKEN="$TOKEN" "$PY" "$HERE/console_browser.py" --base "$BASE" --out "$ARTIFACTS" --safetune "$SAFETUNE" \
  || fail "the browser test failed (screenshots so far in $ARTIFACTS)"
ok
for shot in console-desktop.png console-narrow.png; do
  [[ -s "$ARTIFACTS/$shot" ]] || fail "no screenshot $ARTIFACTS/$shot"
  ok
done
finish
