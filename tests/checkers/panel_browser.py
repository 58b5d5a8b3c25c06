"""Drives the instrument panel's page in Debian's headless Chromium, as a
person would (tests/tests/panel*.rs judge what it prints).

    panel_browser.py --url http://127.0.0.1:PORT/ [--screenshot OUT.png]
        [--watch-s 3] [--tune KEY=VALUE] [--trigger] [--seek T]
        [--wait-event-kind KIND [--wait-event-key KEY]] [--timeout-s 30]

Steps, in order: load the page; wait for body[data-connected=true] and for
data-samples > 0 on both orbits; sample both orbits' data-x-um/data-y-um
every 0.2 s for --watch-s s; with --tune, select KEY in #tune-key, clear
#tune-value and type VALUE, click #tune-apply and wait for #tune-status to
change (its data-seq); with --trigger, click #drop-trigger and wait for
#trigger-status; with --seek (file mode), set #time-slider as a drag would
(value + input + change events) and wait for a position message near T;
with --wait-event-kind, wait for li[data-kind=KIND] in #event-log (and,
with --wait-event-key, data-key=KEY: a parameter change of that key); take
a 1280x800 screenshot.

stdout: one JSON object
  {"orbit": [[t_wall_s, x1_um, y1_um, x2_um, y2_um, samples1], ...],
   "levitation_state", "ctrl_state", "tune": {"ok", "text"} | null,
   "trigger": {"ok", "text"} | null, "seek": {...} | null,
   "events": [{"kind", "source", "key", "old", "new", "tick", "text"}],
   "counters": {name: value}, "spectrum_peak_hz", "source",
   "connected", "controls_disabled", "screenshot", "js_errors": [...]}
t_wall_s counts from the first sample. Exit 0 when it ran (the values are
the caller's to judge), 1 with a message on stderr on a timeout or error.
--timeout-s bounds each wait.
"""
import argparse
import json
import sys
import time

from selenium import webdriver
from selenium.common.exceptions import TimeoutException, WebDriverException
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.by import By
from selenium.webdriver.common.keys import Keys
from selenium.webdriver.support.ui import Select, WebDriverWait

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
WIDTH, HEIGHT = 1280, 800


class CheckError(Exception):
    pass


_T0 = time.monotonic()
VERBOSE = False


def log(msg):
    if VERBOSE:
        print(f"panel_browser: {time.monotonic() - _T0:7.3f} s {msg}", file=sys.stderr, flush=True)


def num(s):
    """A number from an attribute or a cell's text, else None."""
    if s is None:
        return None
    s = str(s).strip()
    if s == "":
        return None
    try:
        v = float(s)
    except ValueError:
        return None
    return int(v) if v.is_integer() and "." not in s and "e" not in s.lower() else v


def wait(driver, timeout, what, cond):
    try:
        return WebDriverWait(driver, timeout, poll_frequency=0.1).until(lambda d: cond(d))
    except TimeoutException:
        raise CheckError(f"timed out after {timeout:g} s waiting for {what}") from None


def start_browser():
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", f"--window-size={WIDTH},{HEIGHT}",
              "--disable-dev-shm-usage", "--hide-scrollbars", "--force-device-scale-factor=1",
              "--no-first-run", "--no-default-browser-check", "--disable-extensions",
              "--disable-background-networking", "--disable-component-update", "--disable-sync"):
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
    # the viewport, not the window, is what the page is laid out for
    try:
        driver.execute_cdp_cmd("Emulation.setDeviceMetricsOverride",
                               {"width": WIDTH, "height": HEIGHT, "deviceScaleFactor": 1, "mobile": False})
    except WebDriverException:
        driver.set_window_size(WIDTH, HEIGHT)
    return driver


ORBITS_JS = """
const a = document.getElementById('orbit-amb1'), b = document.getElementById('orbit-amb2');
if (!a || !b) return null;
return [a.getAttribute('data-x-um'), a.getAttribute('data-y-um'),
        b.getAttribute('data-x-um'), b.getAttribute('data-y-um'),
        a.getAttribute('data-samples'), b.getAttribute('data-samples')];
"""

STATE_JS = """
const txt = (id) => { const e = document.getElementById(id); return e ? e.textContent.trim() : null; };
const attr = (id, k) => { const e = document.getElementById(id); return e ? e.getAttribute(k) : null; };
const events = Array.from(document.querySelectorAll('#event-log > li')).map((li) => ({
  kind: li.getAttribute('data-kind'), source: li.getAttribute('data-source'),
  key: li.getAttribute('data-key'), old: li.getAttribute('data-old'), new: li.getAttribute('data-new'),
  tick: li.getAttribute('data-tick'),
  text: (li.querySelector('.txt') || li).textContent.trim(),
}));
const counters = {};
for (const tr of document.querySelectorAll('#counters tr[data-name]')) {
  const v = tr.querySelector('.value');
  counters[tr.getAttribute('data-name')] = v ? v.textContent.trim() : null;
}
const dis = (id) => { const e = document.getElementById(id); return e ? e.disabled : null; };
return {
  levitation_state: txt('levitation-state'), ctrl_state: txt('ctrl-state'),
  events, counters,
  spectrum_peak_hz: attr('spectrum', 'data-peak-hz'),
  source: document.body.getAttribute('data-source'),
  connected: document.body.getAttribute('data-connected'),
  run_ended: document.body.getAttribute('data-run-ended'),
  controls_disabled: {tune_key: dis('tune-key'), tune_value: dis('tune-value'),
                      tune_apply: dis('tune-apply'), drop_trigger: dis('drop-trigger')},
};
"""


def attr(driver, css, name):
    return driver.execute_script(
        "const e = document.querySelector(arguments[0]); return e ? e.getAttribute(arguments[1]) : null;", css, name)


def status_of(driver, el_id):
    return driver.execute_script(
        "const e = document.getElementById(arguments[0]);"
        "return e ? {seq: e.getAttribute('data-seq'), ok: e.getAttribute('data-ok'),"
        " pending: e.getAttribute('data-pending'), text: e.textContent.trim()} : null;", el_id)


def wait_status(driver, el_id, before, timeout):
    def changed(d):
        s = status_of(d, el_id)
        return s if s and s["seq"] != before["seq"] else False
    s = wait(driver, timeout, f"#{el_id} to change", changed)
    return {"ok": s["ok"] == "true", "text": s["text"]}


def do_tune(driver, spec, timeout):
    if "=" not in spec:
        raise CheckError(f"--tune wants KEY=VALUE, got {spec!r}")
    key, value = spec.split("=", 1)
    key, value = key.strip(), value.strip()
    sel_el = driver.find_element(By.ID, "tune-key")
    inp = driver.find_element(By.ID, "tune-value")
    btn = driver.find_element(By.ID, "tune-apply")
    if not (sel_el.is_enabled() and inp.is_enabled() and btn.is_enabled()):
        return {"ok": False, "text": "tuning controls are disabled", "disabled": True}
    wait(driver, timeout, f"option {key!r} in #tune-key",
         lambda d: d.execute_script(
             "return Array.from(document.getElementById('tune-key').options).some((o) => o.value === arguments[0]);", key))
    Select(sel_el).select_by_value(key)
    # type as a person: focus, select all, delete, type; check what is there
    for _ in range(3):
        inp.click()
        inp.send_keys(Keys.CONTROL, "a")
        inp.send_keys(Keys.BACKSPACE)
        inp.send_keys(value)
        if inp.get_property("value") == value:
            break
    else:
        raise CheckError(f"#tune-value holds {inp.get_property('value')!r}, not the typed {value!r}")
    before = status_of(driver, "tune-status")
    btn.click()
    return wait_status(driver, "tune-status", before, timeout)


def do_trigger(driver, timeout):
    btn = driver.find_element(By.ID, "drop-trigger")
    if not btn.is_enabled():
        return {"ok": False, "text": "drop-log trigger is disabled", "disabled": True}
    before = status_of(driver, "trigger-status")
    btn.click()
    return wait_status(driver, "trigger-status", before, timeout)


def do_seek(driver, t, timeout):
    slider = driver.find_element(By.ID, "time-slider")
    if not slider.is_displayed():
        raise CheckError("#time-slider is not shown (not file mode?)")
    seq0 = num(slider.get_attribute("data-position-seq")) or 0
    # as a drag ends: the value moves, then input and change fire
    set_to = num(driver.execute_script(
        "const s = arguments[0];"
        "const set = Object.getOwnPropertyDescriptor(HTMLInputElement.prototype, 'value').set;"
        "set.call(s, String(arguments[1]));"
        "const v = s.value;"  # as the slider took it (clamped to its range, on its step)
        "s.dispatchEvent(new Event('input', {bubbles: true}));"
        "s.dispatchEvent(new Event('change', {bubbles: true}));"
        "return v;", slider, t))

    def arrived(d):
        seq = num(attr(d, "#time-slider", "data-position-seq")) or 0
        pos = num(attr(d, "#time-slider", "data-position-s"))
        # a position after the seek, near the target (playback may run on)
        if seq > seq0 and pos is not None and (set_to - 0.25) <= pos <= (set_to + 2.0):
            return pos
        return False
    pos = wait(driver, timeout, f"a position near {t} s after the seek", arrived)
    # let a batch after the seek reach the orbit
    time.sleep(0.3)
    o = driver.execute_script(ORBITS_JS)
    return {"target_s": t, "slider_s": set_to, "position_s": pos,
            "time_display": driver.find_element(By.ID, "time-display").text,
            "orbit_after": [num(o[0]), num(o[1]), num(o[2]), num(o[3]), num(o[4])] if o else None}


def run(a):
    log("starting chromium")
    driver = start_browser()
    log("chromium up")
    try:
        driver.set_page_load_timeout(a.timeout_s)
        driver.get(a.url)
        log("page loaded")
        wait(driver, a.timeout_s, "body[data-connected=true]",
             lambda d: d.execute_script("return document.body && document.body.getAttribute('data-connected') === 'true';"))

        def have_samples(d):
            o = d.execute_script(ORBITS_JS)
            return o is not None and (num(o[4]) or 0) > 0 and (num(o[5]) or 0) > 0
        wait(driver, a.timeout_s, "data-samples > 0 on both orbits", have_samples)

        log("connected, samples arriving")
        orbit = []
        t0 = time.monotonic()
        while True:
            now = time.monotonic() - t0
            o = driver.execute_script(ORBITS_JS)
            orbit.append([round(now, 3), num(o[0]), num(o[1]), num(o[2]), num(o[3]), num(o[4])])
            if now >= a.watch_s:
                break
            time.sleep(max(0.0, 0.2 * len(orbit) - (time.monotonic() - t0)))

        log("watched")
        tune = do_tune(driver, a.tune, a.timeout_s) if a.tune else None
        log(f"tune: {tune}")
        trigger = do_trigger(driver, a.timeout_s) if a.trigger else None
        log(f"trigger: {trigger}")
        seek = do_seek(driver, a.seek, a.timeout_s) if a.seek is not None else None
        if a.wait_event_kind:
            kind, key = a.wait_event_kind, a.wait_event_key
            wait(driver, a.timeout_s, f"an event of kind {kind!r} (key {key!r}) in #event-log",
                 lambda d: d.execute_script(
                     "return Array.from(document.querySelectorAll('#event-log > li'))"
                     ".some((li) => li.getAttribute('data-kind') === arguments[0]"
                     " && (arguments[1] === null || li.getAttribute('data-key') === arguments[1]));",
                     kind, key))

        log("collecting")
        st = driver.execute_script(STATE_JS)
        shot = None
        if a.screenshot:
            if not driver.save_screenshot(a.screenshot):
                raise CheckError(f"could not write the screenshot {a.screenshot}")
            shot = a.screenshot
        logs = driver.get_log("browser")
        js_errors = [e.get("message", "") for e in logs if e.get("level") == "SEVERE"]
        events = [{"kind": e["kind"], "source": e["source"], "key": e["key"], "old": num(e["old"]),
                   "new": num(e["new"]), "tick": num(e["tick"]), "text": e["text"]} for e in st["events"]]
        counters = {k: num(v) for k, v in st["counters"].items()}
        return {
            "orbit": orbit,
            "levitation_state": st["levitation_state"],
            "ctrl_state": st["ctrl_state"],
            "tune": tune,
            "trigger": trigger,
            "seek": seek,
            "events": events,
            "counters": counters,
            "spectrum_peak_hz": num(st["spectrum_peak_hz"]),
            "source": st["source"],
            "connected": st["connected"] == "true",
            "run_ended": st["run_ended"] == "true",
            "controls_disabled": st["controls_disabled"],
            "screenshot": shot,
            "js_errors": js_errors,
        }
    finally:
        log("quitting")
        driver.quit()
        log("done")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--url", required=True)
    ap.add_argument("--screenshot")
    ap.add_argument("--watch-s", type=float, default=3.0)
    ap.add_argument("--tune", metavar="KEY=VALUE")
    ap.add_argument("--trigger", action="store_true")
    ap.add_argument("--seek", type=float, metavar="T")
    ap.add_argument("--wait-event-kind", metavar="KIND")
    ap.add_argument("--wait-event-key", metavar="KEY")
    ap.add_argument("--timeout-s", type=float, default=30.0)
    ap.add_argument("--verbose", action="store_true", help="stage timings on stderr")
    a = ap.parse_args()
    global VERBOSE
    VERBOSE = a.verbose
    try:
        out = run(a)
    except CheckError as e:
        print(f"panel_browser: {e}", file=sys.stderr)
        return 1
    except WebDriverException as e:
        print(f"panel_browser: webdriver: {e.msg or e}", file=sys.stderr)
        return 1
    except Exception as e:  # noqa: BLE001 - any failure is the checker's exit 1
        print(f"panel_browser: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    json.dump(out, sys.stdout)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
