#!/usr/bin/env python3
"""Makes docs/console.png (not a test; ctest does not run it): a session of a simulated rat
(DS rises to ~1.7 V, falls below 0 past ~2.6 V; Gaussian noise, seeded) with the three seeds,
seven suggestions of the session's policy answered through the API, and an eighth pending, shown
by the console in headless Chromium at 1440 px.

  safetune serve --db /tmp/shot.db --listen 127.0.0.1:8099 &
  SAFETUNE_TEST_TOKEN=$(cat /tmp/shot.db.admin-token) /usr/bin/python3 \\
      tests/integration/console_screenshot.py http://127.0.0.1:8099 docs/console.png
"""
import json
import math
import os
import random
import sys
import time
import urllib.request

from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.by import By

base, out = sys.argv[1], sys.argv[2]
token = os.environ["SAFETUNE_TEST_TOKEN"]


def call(method, path, body=None):
    headers = {"Authorization": "Bearer " + token}
    data = None
    if body is not None:
        headers["Content-Type"] = "application/json"
        data = json.dumps(body).encode()
    req = urllib.request.Request(base + path, data=data, headers=headers, method=method)
    with urllib.request.urlopen(req) as r:
        return json.loads(r.read())


rng = random.Random(3)


def rat(a):
    return round(0.45 * math.exp(-((a - 1.7) / 1.0) ** 2) - 0.1 * max(0, a - 2.3) + rng.gauss(0, 0.03), 3)


s = call("POST", "/v1/sessions", {"model_type": "admets", "subject_id": "ARN052", "name": "ARN052-week1",
                                  "safety": {"hard_max": 3.5, "max_step": 0.5, "safe_below": 1.5}, "seed": 42})
sid = s["id"]
for a in (0, 0.5, 1):
    call("POST", f"/v1/sessions/{sid}/observations",
         {"setting": {"amplitude": a}, "outcome": {"ds": rat(a)}, "status": "completed"})
for _ in range(7):
    sug = call("POST", f"/v1/sessions/{sid}/suggestions")
    a = sug["setting"]["amplitude"]
    call("POST", f"/v1/sessions/{sid}/observations",
         {"setting": {"amplitude": a}, "outcome": {"ds": rat(a)}, "status": "completed", "suggestion_id": sug["id"]})
call("POST", f"/v1/sessions/{sid}/suggestions")

opts = webdriver.ChromeOptions()
opts.binary_location = "/usr/bin/chromium"
for arg in ["--headless=new", "--window-size=1440,1250", "--force-device-scale-factor=1", "--hide-scrollbars"]:
    opts.add_argument(arg)
if os.geteuid() == 0:
    opts.add_argument("--no-sandbox")
driver = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=opts)
try:
    driver.get(base + "/ui/")
    time.sleep(0.5)
    driver.find_element(By.CSS_SELECTOR, '#sign-in input[name="token"]').send_keys(token + "\n")
    time.sleep(1)
    driver.get(base + f"/ui/#/sessions/{sid}")
    time.sleep(2)
    driver.save_screenshot(out)
finally:
    driver.quit()
print(out)
