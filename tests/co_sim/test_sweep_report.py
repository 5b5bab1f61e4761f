"""report.html of a sweep: content worked out by hand from made-up records, rendered in headless Chromium
(Debian's chromium and chromium-driver, which make installs) with no console errors and nothing loaded from
outside the file."""

import shutil
from pathlib import Path

import pytest

from co_sim.sweep import Case, SweepFile
from co_sim.sweep_report import write_report

CHROMIUM = shutil.which("chromium")
CHROMEDRIVER = shutil.which("chromedriver")


def _rec(case: Case, on: bool, d: float | None, adh: float = 0.9, key: str = "k1", error: str | None = None,
         alg: str = "fuzzy") -> dict:
    r = {"case": case.case_id, "scenario": case.scenario, "overrides": case.overrides, "abs": on,
         "algorithm": alg, "key": key, "wall_s": 0.1}
    if error:
        r.update(status="failed", error=error)
    else:
        r.update(status="ok", kpi={"stopping_distance_m": d, "adhesion_utilisation": adh, "wheel_lock_time_s": 0.0})
    return r


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    d = tmp_path_factory.mktemp("report")
    cases = [Case(f"{s}__abs.enabled={on}", f"/x/{s}.toml", {"abs.enabled": on})
             for s in ("dry", "split", "wet", "ice") for on in (True, False)]
    c = {x.case_id: x for x in cases}
    records = {
        "dry__abs.enabled=True": _rec(c["dry__abs.enabled=True"], True, 20.0, 0.95),
        "dry__abs.enabled=False": _rec(c["dry__abs.enabled=False"], False, 23.0, 0.80),
        "split__abs.enabled=True": _rec(c["split__abs.enabled=True"], True, 25.0),     # longer than no ABS
        "split__abs.enabled=False": _rec(c["split__abs.enabled=False"], False, 24.0),
        "wet__abs.enabled=True": _rec(c["wet__abs.enabled=True"], True, 30.0, key="k2"),  # longer than before
        "wet__abs.enabled=False": _rec(c["wet__abs.enabled=False"], False, 33.0),
        "ice__abs.enabled=True": _rec(c["ice__abs.enabled=True"], True, None,
                                      error="SimulationError: <fmi2DoStep> & co failed"),
    }
    hist = [_rec(c["wet__abs.enabled=True"], True, 29.0, key="k1"), *records.values()]
    path = write_report(d, SweepFile(d / "s.toml", "made-up sweep", cases), records, hist, 1.0)
    return path


def test_report_content(report):
    text = report.read_text()
    assert "&lt;fmi2DoStep&gt; &amp; co failed" in text          # escaped, shown as written
    assert text.count("<svg") == 1
    assert "8 case(s): 6 ok, 1 failed, 1 without a result" in text


@pytest.fixture(scope="module")
def browser():
    assert CHROMIUM and CHROMEDRIVER, "chromium and chromium-driver are missing: run make (it installs them)"
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1400,900"):
        opts.add_argument(a)
    opts.binary_location = CHROMIUM
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    drv = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
    yield drv
    drv.quit()


def test_report_renders_in_chromium(report, browser):
    from selenium.webdriver.common.by import By

    browser.get(Path(report).as_uri())
    assert browser.title == "sweep made-up sweep"
    js = browser.execute_script
    assert browser.get_log("browser") == []                       # no console messages at all
    assert js("return performance.getEntriesByType('resource').length") == 0    # self-contained
    rows = browser.find_elements(By.CSS_SELECTOR, "#kpi tbody tr")
    assert [r.find_elements(By.TAG_NAME, "td")[0].text for r in rows] == ["dry", "split", "wet", "ice"]
    marked = [r.find_elements(By.TAG_NAME, "td")[0].text for r in rows if "worse" in r.get_attribute("class")]
    assert marked == ["split", "wet"]
    cells = rows[2].find_elements(By.TAG_NAME, "td")
    assert [cells[i].text for i in (2, 3, 4)] == ["29", "30", "33"]      # previous, ABS, no ABS
    assert rows[3].find_elements(By.TAG_NAME, "td")[3].text == "failed"
    fail = browser.find_elements(By.CSS_SELECTOR, "#failures tbody tr td")
    assert fail[0].text == "ice__abs.enabled=True" and fail[2].text == "SimulationError: <fmi2DoStep> & co failed"
    svg = browser.find_element(By.CSS_SELECTOR, ".plots svg")
    assert svg.size["width"] > 400 and svg.size["height"] > 100
    # sorting by the ABS stopping distance, then the filter
    browser.find_element(By.CSS_SELECTOR, '#kpi th[data-col="3"]').click()
    rows = browser.find_elements(By.CSS_SELECTOR, "#kpi tbody tr")
    assert [r.find_elements(By.TAG_NAME, "td")[0].text for r in rows] == ["dry", "split", "wet", "ice"]
    browser.find_element(By.CSS_SELECTOR, '#kpi th[data-col="3"]').click()
    rows = browser.find_elements(By.CSS_SELECTOR, "#kpi tbody tr")
    assert [r.find_elements(By.TAG_NAME, "td")[0].text for r in rows] == ["wet", "split", "dry", "ice"]
    browser.find_element(By.ID, "only-worse").click()
    shown = [r.find_elements(By.TAG_NAME, "td")[0].text for r in rows if r.is_displayed()]
    assert shown == ["wet", "split"]
    assert browser.get_log("browser") == []
