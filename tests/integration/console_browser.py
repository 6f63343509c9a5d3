#!/usr/bin/env python3
"""The clinician's console end to end in headless Chromium (run by console.sh, which starts the
server and passes its base URL; the admin token comes in $SAFETUNE_TEST_TOKEN, never argv).

Signs in, creates an ADMETS session from the generated form (first with a bad epsilon: the API's
field error must appear next to that field) for the subject `<img src=x onerror=alert(1)>`,
records the three safe seeds through the "Record outcome" form, asks for the next setting and
checks that the page shows exactly the API's pending suggestion, records its outcome, and checks
that the chart (markers, suggestion line) and the posterior table updated and equal the API's
numbers, and that the audit trail shows the recorded outcomes (the API's rows, the subject as
text). Then an aircraft session: created from the same form (its own fields and the policies the
API lists), one excitation told through its record form and two through the API (a damaged GTM
flown by `safetune sim aircraft run`), and one ask from the state form, shown exactly as the API
stored it, with the traces and their bounds. Along the way: the subject renders as text everywhere (no <img>, no alert), the token
lives only in sessionStorage (not in the URL, localStorage or a cookie), every control has a
label, the form's Idempotency-Key makes a replay of its request record nothing, the browser logs
no error or CSP violation, and sign-out clears the token. Saves desktop and narrow screenshots.
Exit status 0 on success, 1 on the first failed check (with a screenshot of the moment)."""

import argparse
import json
import math
import os
import subprocess
import sys
import time
import urllib.error
import urllib.request

from selenium import webdriver
from selenium.common.exceptions import NoAlertPresentException, TimeoutException
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.common.by import By
from selenium.webdriver.common.keys import Keys
from selenium.webdriver.support import expected_conditions as EC
from selenium.webdriver.support.select import Select
from selenium.webdriver.support.ui import WebDriverWait

XSS = "<img src=x onerror=alert(1)>"
CONTROLS = ["elevator_deg", "aileron_deg", "rudder_deg", "throttle_pct"]
HALF_RANGE = {"elevator_deg": 19, "aileron_deg": 20, "rudder_deg": 30, "throttle_pct": 32}  # the defaults
SEEDS = [(0, 0.05), (0.5, 0.21), (1, 0.34)]  # (amplitude V, DS): a rat still improving at 1 V
CHECKS = 0


class CheckFailed(Exception):
    pass


def check(cond, what):
    global CHECKS
    if not cond:
        raise CheckFailed(what)
    CHECKS += 1


def fmt_amp(x):
    """The console's fmtAmp: rounded to 1e-6, shortest form (0.15000000000000002 -> 0.15)."""
    v = round(x * 1e6) / 1e6
    return str(int(v)) if v == int(v) else repr(v)


def aircraft_fixture(safetune, workdir):
    """Three told decisions (2 held actions of 0.2 s each) of a GTM with a 5 % wing-tip loss flown
    from the nominal trim by `safetune sim aircraft run`, as tests/integration/aircraft.sh does:
    small deterministic deviations from trim (the excitation an ask needs first)."""
    run = lambda *a: json.loads(subprocess.run([safetune, "sim", "aircraft", *a, "--json"], check=True,
                                               capture_output=True, text=True, timeout=120).stdout)
    trim = run("trim")
    scaled = [(0.1, 0, 0, 0), (-0.1, 0.1, 0, 0), (0, -0.1, 0.1, 0), (0.05, 0, -0.1, 0.05), (0, 0.05, 0, -0.05), (0, 0, 0, 0)]
    steps = [{k: trim[k] + HALF_RANGE[k] * u for k, u in zip(CONTROLS, s)} for s in scaled]
    schedule = os.path.join(workdir, "aircraft-schedule.json")
    with open(schedule, "w") as f:
        json.dump([dict(st, t_s=0 if i == 0 else i * 0.2 - 0.025) for i, st in enumerate(steps)], f)
    flown = run("run", "--damage", '{"wing_tip": {"fraction": 0.05}}', "--controls", schedule, "--seconds", "1.20")
    check(flown["ok"], f"the plant flew the excitation ({flown.get('message')})")
    obs = flown["observations"]
    state = lambda row: {k: v[row] for k, v in obs.items()}  # plant rows every 0.05 s: 4 per action
    tells = [{"setting": {"steps": steps[2 * i:2 * i + 2]},
              "outcome": {"states": [state(4 * (2 * i + j)) for j in range(3)]}, "status": "completed"}
             for i in range(3)]
    return trim, tells


class Api:
    def __init__(self, base, token):
        self.base, self.token = base, token

    def call(self, method, path, body=None, headers=None):
        h = {"Authorization": f"Bearer {self.token}", **(headers or {})}
        data = None
        if body is not None:
            h["Content-Type"] = "application/json"
            data = json.dumps(body).encode()
        req = urllib.request.Request(self.base + path, data=data, headers=h, method=method)
        try:
            with urllib.request.urlopen(req, timeout=30) as r:
                return r.status, json.loads(r.read() or b"null")
        except urllib.error.HTTPError as e:
            return e.code, json.loads(e.read() or b"null")


class Console:
    def __init__(self, args):
        self.base = args.base
        self.out = args.out
        self.safetune = args.safetune
        opts = webdriver.ChromeOptions()
        opts.binary_location = "/usr/bin/chromium"
        for a in ["--headless=new", "--disable-gpu", "--window-size=1440,1000", "--disable-dev-shm-usage",
                  "--no-first-run", "--disable-extensions", "--disable-background-networking",
                  "--lang=en-US", "--force-device-scale-factor=1"]:
            opts.add_argument(a)
        if os.geteuid() == 0:
            opts.add_argument("--no-sandbox")  # Chromium refuses to sandbox as root (CI containers)
        opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
        self.driver = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=opts)
        self.driver.set_page_load_timeout(30)
        self.wait = WebDriverWait(self.driver, 30)

    def q(self, css):
        return self.driver.find_element(By.CSS_SELECTOR, css)

    def qa(self, css):
        return self.driver.find_elements(By.CSS_SELECTOR, css)

    def until(self, fn, what):
        try:
            return self.wait.until(lambda d: fn())
        except TimeoutException:
            raise CheckFailed(f"timed out waiting for {what}")

    def js(self, script, *args):
        return self.driver.execute_script(script, *args)

    def field(self, form_css, path):
        return self.q(f'{form_css} [data-field="{path}"]')

    def error_for(self, form_css, path):
        return self.q(f'{form_css} [data-error-for="{path}"]').text

    def type_into(self, element, text):
        element.send_keys(Keys.CONTROL, "a")
        element.send_keys(Keys.DELETE)
        if text:
            element.send_keys(text)

    def no_alert(self, where):
        try:
            alert = self.driver.switch_to.alert
            text = alert.text
            alert.dismiss()
            raise CheckFailed(f"an alert ({text!r}) opened {where}: markup was executed")
        except NoAlertPresentException:
            check(True, "")

    def unlabelled_controls(self):
        return self.js("""
          return [...document.querySelectorAll('input, select, textarea, button')]
            .filter(c => c.offsetParent !== null)
            .filter(c => c.tagName === 'BUTTON' ? !(c.textContent.trim() || c.getAttribute('aria-label'))
                                                : !(c.labels && c.labels.length) && !c.getAttribute('aria-label'))
            .map(c => c.outerHTML.slice(0, 120));""")

    def screenshot(self, name, width, height):
        self.driver.set_window_size(width, height)
        time.sleep(0.3)
        total = self.js("return Math.ceil(document.documentElement.scrollHeight)")
        self.driver.set_window_size(width, min(max(height, total + 140), 6000))
        time.sleep(0.3)
        path = os.path.join(self.out, name)
        self.driver.save_screenshot(path)
        print(f"screenshot: {path}")
        return path


def run(c, api):
    d = c.driver
    # --- Serving: / redirects to the console, which asks for a token.
    d.get(c.base + "/")
    c.until(lambda: c.qa("#sign-in"), "the sign-in form")
    check(d.current_url == c.base + "/ui/", f"/ redirects to /ui/ (at {d.current_url})")
    check(c.q("#sign-out").get_attribute("hidden") is not None, "no sign-out button before signing in")
    check(not c.unlabelled_controls(), f"unlabelled controls: {c.unlabelled_controls()}")

    # --- Sign-in: a wrong token is refused and not kept; the right one is kept in sessionStorage.
    token_input = c.q('#sign-in input[name="token"]')
    check(token_input.get_attribute("type") == "password", "the token field is a password field")
    token_input.send_keys("st_wrong_token", Keys.ENTER)
    c.until(lambda: c.q("#sign-in .field-error").text, "the sign-in error")
    check("not valid" in c.q("#sign-in .field-error").text, "a wrong token is reported")
    check(c.js("return sessionStorage.getItem('safetune.token')") is None, "a wrong token is not stored")
    c.type_into(token_input, api.token)
    token_input.send_keys(Keys.ENTER)
    c.until(lambda: c.qa("#create-session"), "the sessions page with its create form")
    check(c.js("return sessionStorage.getItem('safetune.token')") == api.token, "the token is in sessionStorage")
    check(c.js("return localStorage.length") == 0, "nothing in localStorage")
    check(not d.get_cookies(), "no cookies")
    check(api.token not in d.current_url, "the token is not in the URL")
    check(c.q("#sign-out").get_attribute("hidden") is None, "a sign-out button once signed in")

    # --- Create from the form generated from GET /v1/model-types; a bad value first.
    status, types = api.call("GET", "/v1/model-types")
    admets = next(t for t in types["items"] if t["name"] == "admets")
    for group in ("space", "safety"):
        for key in admets[group]:
            if isinstance(admets[group][key], dict) and "type" not in admets[group][key]:
                for sub in admets[group][key]:
                    if isinstance(admets[group][key][sub], dict):
                        check(c.qa(f'#create-session [data-field="{group}.{key}.{sub}"]'), f"a field for {group}.{key}.{sub}")
            elif isinstance(admets[group][key], dict):
                check(c.qa(f'#create-session [data-field="{group}.{key}"]'), f"a field for {group}.{key}")
    check(c.qa('#create-session [data-field="lambda"]'), "a field for lambda")
    check(not c.unlabelled_controls(), f"unlabelled controls: {c.unlabelled_controls()}")
    form = "#create-session"
    c.field(form, "subject_id").send_keys(XSS)
    c.field(form, "name").send_keys("browser-e2e")
    c.field(form, "seed").send_keys("7")
    c.field(form, "safety.epsilon").send_keys("3")
    c.q(f"{form} button[type=submit]").click()
    c.until(lambda: c.error_for(form, "safety.epsilon"), "the field error next to safety.epsilon")
    check("epsilon" in c.error_for(form, "safety.epsilon"), "the API's message is shown next to the field")
    check(c.field(form, "safety.epsilon").get_attribute("aria-invalid") == "true", "the field is marked invalid")
    c.type_into(c.field(form, "safety.epsilon"), "")
    c.q(f"{form} button[type=submit]").click()
    c.until(lambda: "#/sessions/ses_" in d.current_url, "the new session's page")
    sid = d.current_url.split("#/sessions/")[1]
    c.until(lambda: c.qa("#record-form"), "the record form")
    status, session = api.call("GET", f"/v1/sessions/{sid}")
    check(status == 200 and session["subject_id"] == XSS and session["seed"] == 7, f"the session as created: {session}")
    check(session["safety"]["epsilon"] == 0.05, "an empty field takes the default")

    # --- The subject id is text, never markup.
    check(c.q("#session-subject").text == XSS, "the subject id is shown as text")
    check(c.js("return document.querySelectorAll('img').length") == 0, "no <img> element was created")
    c.no_alert("on the session page")

    # --- A completed outcome without a DS: the API's error appears next to the DS field.
    c.type_into(c.field("#record-form", "setting.amplitude"), "0")
    c.q("#record").click()
    c.until(lambda: c.error_for("#record-form", "outcome.ds"), "the error next to the DS field")
    check("outcome" in c.error_for("#record-form", "outcome.ds"), "the API's message about the outcome")
    status, obs = api.call("GET", f"/v1/sessions/{sid}/observations")
    check(obs["items"] == [], "nothing was recorded")

    # --- Record the three seeds through the form.
    for i, (amp, ds) in enumerate(SEEDS, start=1):
        c.type_into(c.field("#record-form", "setting.amplitude"), str(amp))
        c.type_into(c.field("#record-form", "outcome.ds"), str(ds))
        Select(c.field("#record-form", "status")).select_by_value("completed")
        key = c.q("#record-form").get_attribute("data-idempotency-key")
        c.q("#record").click()
        c.until(lambda: len(c.qa(".observations-table tbody tr")) == i, f"observation {i} in the table")
        check(c.q("#record-form").get_attribute("data-idempotency-key") != key, "a new form gets a new Idempotency-Key")
        if i == 1:
            # The same key and body again (a double click or a retry) records nothing new.
            status, again = api.call("POST", f"/v1/sessions/{sid}/observations",
                                     {"setting": {"amplitude": amp}, "outcome": {"ds": ds}, "status": "completed"},
                                     {"Idempotency-Key": key})
            check(status == 200 and again["seq"] == 1, f"a replay of the form's request returns the stored one ({status})")
    check(len(c.qa(".posterior-chart .obs")) == 3, "three observation markers on the chart")
    status, obs = api.call("GET", f"/v1/sessions/{sid}/observations")
    check([o["setting"]["amplitude"] for o in obs["items"]] == [a for a, _ in SEEDS], "the three seeds are stored once each")
    check(c.qa("#no-pending"), "no pending suggestion yet")

    # --- Ask: the page shows exactly the API's pending suggestion.
    table_before = c.js("return document.querySelector('.posterior-table tbody').textContent")
    c.q("#ask").click()
    c.until(lambda: c.qa("#suggestion-amplitude"), "the suggestion")
    status, sugs = api.call("GET", f"/v1/sessions/{sid}/suggestions")
    pending = [s for s in sugs["items"] if s["state"] == "pending"]
    check(len(pending) == 1, f"one pending suggestion in the API ({len(pending)})")
    sug = pending[0]
    shown = c.q("#suggestion-amplitude")
    check(shown.text == fmt_amp(sug["setting"]["amplitude"]), f"shown {shown.text} V, API {sug['setting']['amplitude']}")
    check(float(shown.get_attribute("data-value")) == sug["setting"]["amplitude"], "the exact amplitude")
    check(c.q("#suggestion").get_attribute("data-suggestion-id") == sug["id"], "the shown suggestion is the API's")
    provenance = c.q("#suggestion .provenance").text
    pv = sug["provenance"]
    check(f"{100 * pv['predicted']['probability_safe']:.1f} %" in provenance, "the probability of safety in words")
    check(("Declared safe" if pv["safety_basis"] == "declared_safe" else "Certified") in provenance, "the safety basis in words")
    check("Binding constraint" in provenance and "Policy meta" in provenance, "binding constraint and policy in words")
    chart_sug = c.q(".posterior-chart .suggestion")
    check(float(chart_sug.get_attribute("data-amplitude")) == sug["setting"]["amplitude"], "the suggestion on the chart")
    check(c.field("#record-form", "setting.amplitude").get_attribute("value") == fmt_amp(sug["setting"]["amplitude"]),
          "the record form is prefilled with the suggestion")
    c.screenshot("console-desktop.png", 1440, 1000)

    # --- Record its outcome; chart and table follow.
    c.driver.set_window_size(1440, 1000)
    c.type_into(c.field("#record-form", "outcome.ds"), "0.41")
    c.q("#record").click()
    c.until(lambda: len(c.qa(".observations-table tbody tr")) == 4, "the fourth observation in the table")
    c.until(lambda: c.qa("#no-pending"), "the suggestion consumed")
    status, sugs = api.call("GET", f"/v1/sessions/{sid}/suggestions/{sug['id']}")
    check(sugs["state"] == "consumed", f"the suggestion is consumed ({sugs['state']})")
    status, obs = api.call("GET", f"/v1/sessions/{sid}/observations")
    check(obs["items"][-1]["suggestion_id"] == sug["id"] and obs["items"][-1]["outcome"]["ds"] == 0.41,
          "the observation names the suggestion")
    check(len(c.qa(".posterior-chart .obs")) == 4, "four observation markers on the chart")
    check(not c.qa(".posterior-chart .suggestion"), "no pending suggestion drawn")
    table_after = c.js("return document.querySelector('.posterior-table tbody').textContent")
    check(table_after != table_before, "the posterior table changed")
    status, post = api.call("GET", f"/v1/sessions/{sid}/posterior")
    rows = c.js("""return [...document.querySelectorAll('.posterior-table tbody tr')]
                     .map(r => [...r.cells].map(td => td.textContent));""")
    check(len(rows) == len(post["grid"]), "one table row per grid point")
    for i in (0, len(rows) // 2, len(rows) - 1):
        check(rows[i][1] == f"{post['mean'][i]:.3f}" and rows[i][4] == f"{100 * post['probability_safe'][i]:.1f} %",
              f"table row {i} equals the API's posterior ({rows[i]})")
    check(f"{post['gp']['data_points']} data points" in c.q(".chart-figure figcaption").text, "the caption follows the fit")
    check(len(c.qa(".posterior-chart .safe-set rect")) >= 1, "the safe set is drawn")
    check(c.qa(".posterior-chart .hard-max") and c.qa(".posterior-chart .max-step"), "hard max and max-step window drawn")

    # --- The audit trail: the recorded outcomes are in it, exactly the API's rows, as text.
    c.until(lambda: len(c.qa('.audit-table [data-action="observation.create"]')) == 4, "four outcomes in the audit trail")
    status, trail = api.call("GET", f"/v1/sessions/{sid}/audit?changes_only=true")
    check(status == 200, f"the audit route ({status})")
    shown_rows = c.js("""return [...document.querySelectorAll('.audit-table tbody tr')]
                           .map(r => [r.cells[0].textContent, r.querySelector('[data-action]').dataset.action,
                                      r.cells[6].textContent]);""")
    check(shown_rows == [[str(r["id"]), r["action"], r["request_id"]] for r in reversed(trail["items"])],
          f"the trail shown is the API's, newest first ({shown_rows[:3]} vs {trail['items'][-3:]})")
    check([r["action"] for r in trail["items"]].count("suggestion.create") == 1, "the ask is in the trail")
    create_row = c.q('.audit-table [data-action="session.create"]').find_element(By.XPATH, "./ancestor::tr")
    check(XSS in create_row.text, "the subject id is text in the audit detail")
    check(c.js("return document.querySelectorAll('img').length") == 0, "no <img> from the audit trail")
    c.no_alert("with the audit trail shown")
    toggle = c.q('.card input[name="changes_only"]')
    toggle.click()
    c.until(lambda: c.qa('.audit-table [data-action="posterior.read"]'), "the reads once 'changes only' is off")
    check(not c.unlabelled_controls(), f"unlabelled controls: {c.unlabelled_controls()}")

    # --- The sessions list: the subject as text, the observation count.
    d.get(c.base + "/ui/#/sessions")
    c.until(lambda: c.qa(".sessions tbody tr"), "the sessions list")
    link = c.q(f'.sessions a[data-session-id="{sid}"]')
    check(link.text == XSS, "the subject id is text in the list")
    check(link.find_element(By.XPATH, "./ancestor::tr").find_elements(By.TAG_NAME, "td")[5].text == "4",
          "the list shows the observation count")
    check(c.js("return document.querySelectorAll('img').length") == 0, "no <img> in the list")
    c.no_alert("on the sessions list")
    check(not c.unlabelled_controls(), f"unlabelled controls: {c.unlabelled_controls()}")

    # --- Filter by subject and paginate (20 a page).
    for i in range(21):
        status, _ = api.call("POST", "/v1/sessions", {"model_type": "admets", "subject_id": "paged", "name": f"p{i:02d}"})
        check(status == 201, f"session p{i:02d}")
    filter_input = c.q('form[role="search"] input[name="subject"]')
    c.type_into(filter_input, "paged")
    filter_input.send_keys(Keys.ENTER)
    c.until(lambda: "subject=paged" in d.current_url and len(c.qa(".sessions tbody tr")) == 20, "page 1 of subject 'paged'")
    names = lambda: [r.find_elements(By.TAG_NAME, "td")[1].text for r in c.qa(".sessions tbody tr")]
    check(names() == [f"p{i:02d}" for i in range(20)], "page 1 holds the first 20, oldest first")
    c.driver.find_element(By.XPATH, "//button[text()='Next page']").click()
    c.until(lambda: names() == ["p20"], "page 2")
    check(c.driver.find_element(By.XPATH, "//button[text()='Next page']").get_attribute("disabled") is not None,
          "no page after the last")
    c.driver.find_element(By.XPATH, "//button[text()='Previous page']").click()
    c.until(lambda: len(names()) == 20, "back on page 1")
    check(not c.qa(f'.sessions a[data-session-id="{sid}"]'), "the filter hides other subjects' sessions")

    # --- Narrow screen: one column, nothing wider than the window.
    d.get(c.base + f"/ui/#/sessions/{sid}")
    c.until(lambda: c.qa("#record-form"), "the session page again")
    c.q("#ask").click()
    c.until(lambda: c.qa("#suggestion-amplitude"), "a second suggestion")
    c.screenshot("console-narrow.png", 390, 900)
    overflow = c.js("return document.documentElement.scrollWidth - window.innerWidth")
    check(overflow <= 1, f"no horizontal scrolling at 390 px ({overflow} px too wide)")

    # --- A failed delivery: no outcome, drawn as a cross, and the suggestion stays pending.
    d.set_window_size(1440, 1000)
    pending_id = c.q("#suggestion").get_attribute("data-suggestion-id")
    Select(c.field("#record-form", "status")).select_by_value("failed")
    check(not c.field("#record-form", "outcome.ds").is_enabled(), "no outcome field for a failed delivery")
    c.q("#record").click()
    c.until(lambda: len(c.qa(".observations-table tbody tr")) == 5, "the failed observation in the table")
    check(len(c.qa(".posterior-chart .obs-failed")) == 1, "the failed delivery is drawn as its own marker")
    status, still = api.call("GET", f"/v1/sessions/{sid}/suggestions/{pending_id}")
    check(still["state"] == "pending", f"a failed delivery leaves the suggestion pending ({still['state']})")
    check(c.q("#suggestion").get_attribute("data-suggestion-id") == pending_id, "and the page still shows it")

    # --- Nothing allowed: the reason is shown, and no setting is offered instead.
    status, closed = api.call("POST", "/v1/sessions", {"model_type": "admets", "subject_id": "no-safe-setting",
                                                       "safety": {"safe_settings": []}})
    check(status == 201, f"a session that declares nothing safe ({status})")
    d.set_window_size(1440, 1000)
    d.get(c.base + f"/ui/#/sessions/{closed['id']}")
    c.until(lambda: c.qa("#ask"), "the ask button")
    # Keyboard only: Tab from the top of the page reaches the button, Enter presses it.
    c.js("document.activeElement && document.activeElement.blur(); window.scrollTo(0, 0);")
    for _ in range(40):
        if c.js("return document.activeElement.id") == "ask":
            break
        ActionChains(d).send_keys(Keys.TAB).perform()
    check(c.js("return document.activeElement.id") == "ask", "Tab reaches the ask button")
    check(c.js("return getComputedStyle(document.activeElement).outlineStyle") != "none", "the focus is visible")
    ActionChains(d).send_keys(Keys.ENTER).perform()
    c.until(lambda: c.qa("#no-safe-setting"), "the no_safe_setting reason")
    check("no_safe_anchor" in c.q("#no-safe-setting").text, "the reason code is shown")
    check(not c.qa("#suggestion-amplitude"), "no suggestion is shown when nothing is safe")
    status, none = api.call("GET", f"/v1/sessions/{closed['id']}/suggestions")
    check(status == 200 and none["items"] == [], "nothing was stored")

    # --- An aircraft session: the same create form, its own fields and policies.
    trim, tells = aircraft_fixture(c.safetune, c.out)
    aircraft = next(t for t in types["items"] if t["name"] == "aircraft")
    d.get(c.base + "/ui/#/sessions")
    c.until(lambda: c.qa("#create-session"), "the create form")
    Select(c.field(form, "model_type")).select_by_value("aircraft")
    c.until(lambda: c.qa(f'{form} [data-field="space.horizon"]'), "the aircraft's fields")
    check(not c.qa(f'{form} [data-field="safety.hard_max"]'), "no ADMETS field in the aircraft form")
    policy = Select(c.field(form, "policy"))
    check([o.get_attribute("value") for o in policy.options] == aircraft["policies"], "the policies the API lists")
    check(policy.first_selected_option.get_attribute("value") == aircraft["default_policy"], "its default chosen")
    check(not c.unlabelled_controls(), f"unlabelled controls: {c.unlabelled_controls()}")
    c.field(form, "subject_id").send_keys("gtm-browser")
    c.field(form, "seed").send_keys("7")
    c.q(f"{form} button[type=submit]").click()
    c.until(lambda: "#/sessions/ses_" in d.current_url and d.current_url.split("#/sessions/")[1] != sid, "the aircraft session's page")
    asid = d.current_url.split("#/sessions/")[1]
    status, asession = api.call("GET", f"/v1/sessions/{asid}")
    check(status == 200 and asession["model_type"] == "aircraft" and asession["policy"] == aircraft["default_policy"],
          f"an aircraft session ({asession.get('model_type')}, {asession.get('policy')})")
    centre = asession["derived"]["sphere"]["centre"]
    check(abs(centre["alpha_deg"] - trim["alpha_deg"]) < 1e-6 and abs(centre["tas_fps"] - trim["tas_fps"]) < 1e-6,
          "the sphere is centred on the simulator's trim")
    c.until(lambda: c.qa("#record-form") and c.qa("#ask-form"), "the aircraft's record and ask forms")
    check(len(c.qa(".trace-panel")) == 10, "nine sphere dimensions and the L1 distance")
    check(not c.unlabelled_controls(), f"unlabelled controls: {c.unlabelled_controls()}")

    # One excitation through the record form, two through the API.
    first = tells[0]
    for k, step in enumerate(first["setting"]["steps"]):
        for ctl in CONTROLS:
            c.type_into(c.field("#record-form", f"setting.steps[{k}].{ctl}"), repr(step[ctl]))
    c.js("arguments[0].value = arguments[1];", c.field("#record-form", "outcome.states"),
         json.dumps(first["outcome"]["states"]))
    c.q("#record").click()
    c.until(lambda: len(c.qa(".observations-table tbody tr")) == 1, "the first aircraft observation")
    status, aobs = api.call("GET", f"/v1/sessions/{asid}/observations")
    check(aobs["items"][0]["setting"] == first["setting"] and aobs["items"][0]["outcome"] == first["outcome"],
          "the form told exactly the steps and states entered")
    check(len(c.qa(".trace-alpha_deg .state-point")) == 3, "x_t and the two states after it on the α trace")
    for t in tells[1:]:
        status, _ = api.call("POST", f"/v1/sessions/{asid}/observations", t)
        check(status == 201, f"an excitation told through the API ({status})")
    d.refresh()
    c.until(lambda: c.qa("#ask-form") and len(c.qa(".observations-table tbody tr")) == 3, "the page with three tells")
    last = tells[-1]["outcome"]["states"][-1]
    check(float(c.field("#ask-form", "state.tas_fps").get_attribute("value")) == last["tas_fps"],
          "the ask form holds the last state told")
    rows = c.js("return [...document.querySelectorAll('.states-table tbody tr')].map(r => r.cells[2].textContent)")
    check(len(rows) == 9 and rows[-1] == f"{last['tas_fps']:.2f}", f"the states table ({rows[-1:]})")

    # Ask: the steps shown are the API's, with the predicted return and the traces' bounds.
    c.q("#ask").click()
    c.until(lambda: c.qa("#suggestion .steps-table") or c.qa("#no-safe-setting"), "the aircraft suggestion")
    status, asugs = api.call("GET", f"/v1/sessions/{asid}/suggestions")
    apending = [s for s in asugs["items"] if s["state"] == "pending"]
    if apending:
        shown_steps = c.js("""return [...document.querySelectorAll('#suggestion .steps-table tbody tr')].map(r =>
            Object.fromEntries([...r.querySelectorAll('[data-control]')].map(e => [e.dataset.control, Number(e.dataset.value)])));""")
        check(shown_steps == apending[0]["setting"]["steps"], f"the steps shown are the API's ({shown_steps})")
        check(c.q("#suggestion").get_attribute("data-suggestion-id") == apending[0]["id"], "the API's suggestion")
        check("back in the sphere of safety" in c.q("#suggestion .provenance").text, "the return probability in words")
        check(len(c.qa(".trace-chart .predicted")) >= 9, "the predicted state drawn on the traces")
        check(float(c.field("#record-form", "setting.steps[0].elevator_deg").get_attribute("value"))
              == apending[0]["setting"]["steps"][0]["elevator_deg"], "the record form holds the suggested steps")
    else:
        check("no_safe" in c.q("#no-safe-setting").text, "no pending suggestion: the reason is shown")
    check(len(c.qa(".trace-panel .bound")) == 10, "every trace has its bound")
    c.screenshot("console-aircraft.png", 1440, 1000)
    d.set_window_size(1440, 1000)

    # --- Replays: a CSV from this computer, the info-gain curve, the API's numbers.
    csv_path = os.path.join(c.out, "replay-rat.csv")  # kept beside the screenshots
    with open(csv_path, "w") as f:
        f.write("rat_id,amplitude_v,ds\n")
        for i in range(21):  # a simulated rat: DS rises to ~2 V, then falls (two readings each)
            a = 0.2 * i
            for k in (0, 1):
                f.write(f"sim-rat,{a:.2f},{0.4 * math.exp(-((a - 2.0) / 1.2) ** 2) - 0.05 + 0.02 * k:.4f}\n")
    d.get(c.base + "/ui/#/replays")
    c.until(lambda: c.qa("#replay-form"), "the replay form")
    check(not c.unlabelled_controls(), f"unlabelled controls: {c.unlabelled_controls()}")
    c.q('#replay-form input[type="file"]').send_keys(csv_path)
    c.until(lambda: c.qa('#replay-form select[name="subject"] option[value="sim-rat"]'), "the CSV's subjects")
    Select(c.q('#replay-form select[name="policy"]')).select_by_value("bao")
    for name, value in (("trials", "2"), ("steps", "4"), ("seed", "3")):
        c.type_into(c.q(f'#replay-form input[name="{name}"]'), value)
    c.q("#replay-form button[type=submit]").click()
    c.until(lambda: c.qa(".replay-result .series circle"), "the info-gain curve")
    check(len(c.qa(".replay-result .series circle")) == 4, "one point per step")
    with open(csv_path, "rb") as f:
        req = urllib.request.Request(c.base + "/v1/replays?subject=sim-rat&policy=bao&trials=2&steps=4&seed=3",
                                     data=f.read(), method="POST",
                                     headers={"Authorization": f"Bearer {api.token}", "Content-Type": "text/csv"})
    with urllib.request.urlopen(req, timeout=60) as r:
        replay = json.loads(r.read())
    shown = c.q('.replay-result [data-fact="info gain"]').text
    check(shown.startswith(f"{replay['info_gain']:.3f}"), f"the info gain shown ({shown}) is the API's ({replay['info_gain']})")
    check(c.q('.replay-result [data-fact="unsafe rate"]').text == f"{100 * replay['unsafe_rate']:.1f} %", "the unsafe rate")

    # --- The browser logged no error (a CSP violation would be one).
    # The refusals this test provoked (the wrong token's 401, the bad epsilon's 422, the
    # missing outcome's 400, the no_safe_setting 409) are logged by Chromium as failed loads; anything else (a script
    # error, a CSP violation, a missing asset) fails the test.
    provoked = ("status of 401 (Unauthorized)", "status of 422 (Unprocessable Entity)",
                "status of 400 (Bad Request)", "status of 409 (Conflict)")
    errors = [e for e in d.get_log("browser")
              if e["level"] == "SEVERE" and not any(p in e["message"] for p in provoked)]
    check(not errors, f"browser errors: {errors}")

    # --- Sign-out clears the token.
    d.set_window_size(1440, 1000)
    c.q("#sign-out").click()
    c.until(lambda: c.qa("#sign-in"), "the sign-in form after signing out")
    check(c.js("return sessionStorage.getItem('safetune.token')") is None, "sign-out removes the token")


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--base", required=True)
    parser.add_argument("--out", required=True)
    parser.add_argument("--safetune", required=True, help="the binary (its aircraft simulator flies the excitation)")
    args = parser.parse_args()
    token = os.environ.get("SAFETUNE_TEST_TOKEN", "")
    if not token:
        print("SAFETUNE_TEST_TOKEN is not set", file=sys.stderr)
        return 2
    os.makedirs(args.out, exist_ok=True)
    for stale in ("console-desktop.png", "console-narrow.png", "console-aircraft.png", "console-failure.png"):
        if os.path.exists(os.path.join(args.out, stale)):
            os.remove(os.path.join(args.out, stale))
    c = Console(args)
    try:
        run(c, Api(args.base, token))
    except CheckFailed as e:
        print(f"FAIL: {e}", file=sys.stderr)
        try:
            c.driver.save_screenshot(os.path.join(args.out, "console-failure.png"))
            for entry in c.driver.get_log("browser"):
                print(f"browser: {entry['level']} {entry['message']}", file=sys.stderr)
        except Exception:  # the failure itself is what matters
            pass
        return 1
    finally:
        c.driver.quit()
    print(f"ok: {CHECKS} browser checks passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
