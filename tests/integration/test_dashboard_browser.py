"""The dashboard in a real browser: Debian's headless Chromium, driven through its chromedriver.

A mock mission flies at ten times real time with its dashboard; the page is loaded, and the
tests watch it as an operator would: the phase changes on the page, hover stops the drone
and the event log says so, resume lets it go on, abort asks first and then ends the mission.
A screenshot at mid-mission is kept (``$ALLIGATR_ARTIFACTS``, or ``artifacts/`` in the
checkout). Bound beyond loopback, a control asks for the token and refuses a wrong one.

Nothing here downloads a browser: without ``chromium`` and ``chromedriver`` on the machine the
tests are skipped, unless ``ALLIGATR_REQUIRE_BROWSER`` is set (CI sets it), when they fail.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from test_dashboard_http import MISSION, ROOT, Served

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")
REQUIRED = bool(os.environ.get("ALLIGATR_REQUIRE_BROWSER"))

if not (CHROMIUM and CHROMEDRIVER):
    if REQUIRED:
        pytest.fail("ALLIGATR_REQUIRE_BROWSER is set but chromium or chromedriver is missing "
                    "(apt-get install chromium chromium-driver)", pytrace=False)
    pytest.skip("no chromium and chromedriver (apt-get install chromium chromium-driver)",
                allow_module_level=True)

webdriver = pytest.importorskip("selenium.webdriver")
from selenium.common.exceptions import NoAlertPresentException  # noqa: E402
from selenium.webdriver.chrome.options import Options  # noqa: E402
from selenium.webdriver.chrome.service import Service  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402

ARTIFACTS = Path(os.environ.get("ALLIGATR_ARTIFACTS") or ROOT / "artifacts")


@pytest.fixture
def browser() -> Iterator[webdriver.Chrome]:
    options = Options()
    options.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--window-size=1400,1500"):
        options.add_argument(arg)
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    driver.set_page_load_timeout(30)
    try:
        yield driver
    finally:
        driver.quit()


def _until(condition, timeout_s: float = 60.0, what: str = "") -> object:
    deadline = time.monotonic() + timeout_s
    while True:
        got = condition()
        if got:
            return got
        if time.monotonic() > deadline:
            pytest.fail(f"after {timeout_s} s, still not: {what}")
        time.sleep(0.1)


def _text(driver: webdriver.Chrome, element_id: str) -> str:
    return driver.find_element(By.ID, element_id).text


def _click(driver: webdriver.Chrome, command: str) -> None:
    driver.find_element(By.CSS_SELECTOR, f'button[data-command="{command}"]').click()


def _alert(driver: webdriver.Chrome):
    try:
        return driver.switch_to.alert
    except NoAlertPresentException:
        return None


def _position(served: Served) -> tuple[float, float]:
    drone = served.frame()["drone"]
    return drone["x_m"], drone["y_m"]


def test_an_operator_watches_and_commands_a_mission_in_the_browser(browser):
    served = Served(["run", str(MISSION), "--no-record", "--speed", "10", "--dashboard",
                     "127.0.0.1:0"])
    try:
        browser.get(served.url)
        _until(lambda: "live" in _text(browser, "mode"), 30, "the page loaded")
        first = _until(lambda: _text(browser, "phase") not in ("", "-") and
                       _text(browser, "phase"), 30, "a phase shown")
        _until(lambda: _text(browser, "phase") not in (first, "-"), 60,
               f"the phase changed from {first} on the page")
        assert "updates/s" in _text(browser, "rate")
        _until(lambda: int(_text(browser, "rate").split()[0]) >= 5, 30,
               "at least 5 updates a second")
        _until(lambda: served.frame()["status"]["kind"] == "flying", 30, "flying")

        _click(browser, "hover")
        _until(lambda: _text(browser, "ack").startswith("hover: done"), 30, "hover acknowledged")
        _until(lambda: "HOVERING" in _text(browser, "status"), 30, "the banner says hovering")
        time.sleep(1.0)  # the hold settles
        before = _position(served)
        time.sleep(2.0)  # 20 flight seconds at ten times real time
        after = _position(served)
        assert abs(after[0] - before[0]) < 0.3
        assert abs(after[1] - before[1]) < 0.3
        _until(lambda: "hover from dashboard 127.0.0.1: done" in _text(browser, "log"), 30,
               "the hover in the event log")

        _click(browser, "resume")
        _until(lambda: _text(browser, "ack").startswith("resume: done"), 30, "resumed")
        _until(lambda: "HOVERING" not in _text(browser, "status"), 30, "no longer hovering")

        # mid-mission: data gathered on the first target
        _until(lambda: served.frame()["time_s"] > 120.0, 120, "mid-mission")
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        shot = ARTIFACTS / "dashboard-mid-mission.png"
        assert browser.save_screenshot(str(shot))
        assert shot.stat().st_size > 50_000
        assert browser.find_element(By.ID, "guards").text  # the phase's guards are listed
        assert "rgv_a" in _text(browser, "data")

        _click(browser, "abort")  # asks first; declined, nothing is sent
        alert = _until(lambda: _alert(browser), 10, "abort asks for confirmation")
        assert "Abort the mission?" in alert.text
        alert.dismiss()
        assert _text(browser, "ack") == "abort cancelled"
        assert served.proc.poll() is None

        _click(browser, "abort")
        _until(lambda: _alert(browser), 10, "abort asks again").accept()
        _until(lambda: _text(browser, "ack").startswith("abort: done"), 30, "abort done")
        assert served.wait(60) == 1  # aborted: no success
        _until(lambda: "mission ended" in _text(browser, "status"), 30,
               "the page says the mission ended")
        events = _text(browser, "log")
        assert "abort from dashboard 127.0.0.1: done" in events
    finally:
        served.stop()


def test_beyond_loopback_the_page_asks_for_the_token_and_refuses_a_wrong_one(browser):
    served = Served(["run", str(MISSION), "--no-record", "--wait-start", "--dashboard",
                     "0.0.0.0:0"])
    try:
        assert served.token
        browser.get(served.url.replace("0.0.0.0", "127.0.0.1"))
        _until(lambda: "live" in _text(browser, "mode"), 30, "the page loaded")
        _click(browser, "hover")
        prompt = _until(lambda: _alert(browser), 10, "the page asks for the token")
        assert "token" in prompt.text
        prompt.send_keys("wrong")
        prompt.accept()
        _until(lambda: "refused" in _text(browser, "ack"), 30, "a wrong token refused")
        assert "token" in _text(browser, "ack")
        _click(browser, "hover")  # asked again: the wrong token was forgotten
        prompt = _until(lambda: _alert(browser), 10, "asked again")
        prompt.send_keys(served.token)
        prompt.accept()
        _until(lambda: "waiting for start" in _text(browser, "ack"), 30,
               "the right token reaches the run")
        _until(lambda: any("hover from dashboard" in e["text"] for e in json.loads(
            served.get("/api/frame")[1])["events"]), 30, "the command in the event log")
    finally:
        served.stop()
