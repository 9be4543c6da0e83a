"""The web page, end to end in headless Chromium: upload, map, compute, plot, download, errors,
a phone's width and a keyboard-only flow; and the page's routes (static files, plotly.js)."""

from __future__ import annotations

import csv
import http.client
import io
import json
import math
import re
import zipfile
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import httpx
import pytest

#: The tracked points of the trajectory file. Their names say nothing the service could map,
#: so the landmarks must be chosen in the page; the mapping is deliberately not in column order.
LANDMARKS = {"base": "Marker D", "c7": "Marker B", "head_joint": "Marker A", "vertex": "Marker C"}
TRAJECTORY_FRAMES = 90
GAP_ROWS = (40, 41)  # rows where the head-neck joint was not tracked


# --- the files uploaded: written here, never copied from third-party samples ---------------------

def _movement(t: float) -> tuple[float, float, float]:
    """Absolute segment angles (rad) of a slow nod with some trunk sway."""
    a1 = math.radians(8 * math.sin(2 * math.pi * 0.5 * t))
    a2 = a1 + math.radians(6 * math.sin(2 * math.pi * 0.7 * t))
    a3 = a2 + math.radians(10 * math.sin(2 * math.pi * 0.9 * t))
    return a1, a2, a3


def trajectory_csv() -> bytes:
    """A Kinovea 2023+ Trajectory CSV (every cell quoted, bare `Time` in s) with four named points,
    30 fps, and a two-frame gap in one point."""
    lengths = (50.0, 9.0, 22.0)  # cm: trunk, neck, head
    order = ["Marker A", "Marker B", "Marker C", "Marker D"]
    rows = ['"Time",' + ",".join(f'"{n}/0/X","{n}/0/Y"' for n in order)]
    for i in range(TRAJECTORY_FRAMES):
        t = round(i / 30, 3)
        x, y = 10.0, 20.0
        points = {LANDMARKS["base"]: (x, y)}
        for angle, length, name in zip(_movement(t), lengths, ("c7", "head_joint", "vertex")):
            x, y = x + length * math.sin(angle), y + length * math.cos(angle)
            points[LANDMARKS[name]] = (x, y)
        cells = [f'"{t}"']
        for name in order:
            missing = name == LANDMARKS["head_joint"] and i in GAP_ROWS
            cells += ["", ""] if missing else [f'"{points[name][0]:.4f}"', f'"{points[name][1]:.4f}"']
        rows.append(",".join(cells))
    return ("\r\n".join(rows) + "\r\n").encode()


def angles_csv(names: tuple[str, str, str] = ("seg1", "seg2", "seg3"), frames: int = 120) -> bytes:
    """A generic angle CSV at 60 Hz, degrees, with column names that state neither role nor unit."""
    lines = ["time," + ",".join(names)]
    for i in range(frames):
        t = i / 60
        lines.append(f"{t:.5f}," + ",".join(f"{math.degrees(a):.5f}" for a in _movement(t)))
    return ("\n".join(lines) + "\n").encode()


def broken_csv() -> bytes:
    """A generic CSV whose line 5, column 3 is not a number."""
    return b"time,seg1,seg2,seg3\n0,1,2,3\n0.1,1,2,3\n0.2,1,2,3\n0.3,1,abc,3\n0.4,1,2,3\n"


def upload(name: str, data: bytes) -> dict[str, Any]:
    """A file for Playwright's set_input_files / FileChooser.set_files."""
    return {"name": name, "mimeType": "text/csv", "buffer": data}


# --- helpers -------------------------------------------------------------------------------------

#: The plots of a result whose base is fixed (angle files, uncalibrated points): the base's part
#: of F is not drawn (it is zero), the force at the base (the support force) is.
# F and the joint moments: three lines, then each line's ±1.96 sd band (its two edges)
PLOT_TRACES = {"angles": 6, "smoothing": 3, "velocity": 3, "acceleration": 3, "forces": 9, "moments": 9,
               "strength": 3, "parts-F1": 5, "parts-F2": 5, "parts-F3": 5, "base-force": 2}

PLOTS_JS = """() => [...document.querySelectorAll('.plot')].map(d => ({
    id: d.dataset.plot, traces: d.data.map(t => ({name: t.name, x: t.x, y: t.y})),
    shapes: (d.layout.shapes || []).map(s => ({name: s.name, x0: s.x0, x1: s.x1}))}))"""


def api_result(server: str, name: str, data: bytes, options: dict[str, Any]) -> dict[str, Any]:
    """The JSON API's answer for one file, called directly (not through the page)."""
    r = httpx.post(server + "/v1/inverse-dynamics/files", files=[("files", (name, data, "text/csv"))],
                   data={"options": json.dumps(options)}, timeout=30)
    r.raise_for_status()
    outcome = r.json()["files"][0]
    assert outcome["status"] == "ok", outcome
    return outcome["result"]


def csv_columns(text: str) -> dict[str, list[float]]:
    """The data columns of a result CSV (its leading `#` lines skipped)."""
    lines = [line for line in text.splitlines() if not line.startswith('#')]
    reader = csv.reader(lines)
    header = next(reader)
    rows = list(reader)
    return {name: [float(row[i]) if row[i] else math.nan for row in rows] for i, name in enumerate(header)}


def card(page: Any, filename: str) -> Any:
    return page.locator(".file-card", has=page.get_by_role("heading", name=filename, exact=True))


def add_files(page: Any, *files: dict[str, Any]) -> None:
    page.set_input_files("#file-input", list(files))
    for f in files:
        card(page, f["name"]).wait_for()


def compute(page: Any) -> None:
    page.get_by_role("button", name="Compute forces").click()
    page.wait_for_selector('.plot[data-plot="parts-F3"] .main-svg')


def map_landmarks(page: Any, filename: str) -> None:
    c = card(page, filename)
    labels = {"base": "Base of the trunk", "c7": "C7", "head_joint": "Head–neck joint", "vertex": "Vertex"}
    for key, label in labels.items():
        c.get_by_label(label).select_option(LANDMARKS[key])
    c.get_by_role("radio", name="right").check()


def map_angle_columns(page: Any, filename: str) -> None:
    c = card(page, filename)
    for i, label in enumerate(("θ1 trunk", "θ2 neck", "θ3 head")):
        c.get_by_label(label).select_option(str(i + 2))
    c.get_by_label("Angle unit").select_option("deg")


def drop(page: Any, name: str, text: str) -> None:
    page.evaluate("""([name, text]) => {
        const files = new DataTransfer();
        files.items.add(new File([text], name, {type: "text/csv"}));
        const zone = document.getElementById("drop-zone");
        for (const type of ["dragenter", "dragover", "drop"]) {
            zone.dispatchEvent(new DragEvent(type, {dataTransfer: files, bubbles: true, cancelable: true}));
        }
    }""", [name, text])
    card(page, name).wait_for()


def download(page: Any, button: str) -> bytes:
    with page.expect_download() as info:
        page.get_by_role("button", name=button).click()
    return Path(info.value.path()).read_bytes()


def assert_cursor_colour_unused(page: Any) -> None:
    """The frame cursor's colour is one no trace of any plot uses (lines, bands, markers)."""
    colours = page.evaluate("""() => [...document.querySelectorAll('.plot')].flatMap(d => d._fullData.flatMap(
        t => [t.line && t.line.color, t.fillcolor, t.marker && t.marker.color]).filter(c => typeof c === 'string'))""")
    cursor = page.evaluate("() => getComputedStyle(document.querySelector('.plot-cursor')).borderLeftColor")
    as_rgb = page.evaluate("""cs => cs.map(c => { const e = document.createElement('i'); e.style.color = c;
        document.body.append(e); const v = getComputedStyle(e).color; e.remove(); return v; })""", colours)

    def rgb(c: str) -> tuple[int, ...]:
        return tuple(int(float(x)) for x in c[c.index("(") + 1:c.index(")")].split(",")[:3])
    assert len(colours) > 10 and rgb(cursor) not in {rgb(c) for c in as_rgb}, (cursor, set(as_rgb))


def no_horizontal_scroll(page: Any) -> bool:
    return page.evaluate("() => document.documentElement.scrollWidth <= document.documentElement.clientWidth")


@pytest.mark.browser
def test_trajectory_mapped_in_the_page_plots_and_downloads_what_the_api_gives(open_page, server, screenshot) -> None:
    page = open_page()
    data = trajectory_csv()
    add_files(page, upload("trial_points.csv", data))
    c = card(page, "trial_points.csv")
    facts = c.locator(".figures").inner_text()
    assert "Kinovea Trajectory CSV" in facts and "2023.1+" in facts and str(TRAJECTORY_FRAMES) in facts
    assert c.get_by_label("C7").locator("option").all_inner_texts()[1:] == ["Marker A", "Marker B", "Marker C",
                                                                            "Marker D"]
    map_landmarks(page, "trial_points.csv")
    compute(page)
    screenshot(page, "laptop_results")

    plots = {p["id"]: p for p in page.evaluate(PLOTS_JS)}
    assert {k: len(p["traces"]) for k, p in plots.items()} == PLOT_TRACES
    assert all(len(t["x"]) == len(t["y"]) == TRAJECTORY_FRAMES for p in plots.values() for t in p["traces"])
    options = {"landmarks": LANDMARKS, "facing": "right"}
    expected = api_result(server, "trial_points.csv", data, options)
    forces = plots["forces"]["traces"]
    assert [t["y"] for t in forces[:3]] == [expected["F1"], expected["F2"], expected["F3"]]
    theta1 = plots["angles"]["traces"][0]["y"]
    assert theta1 == pytest.approx([math.degrees(v) for v in expected["kinematics"]["theta1"]], rel=1e-12, abs=1e-12)
    # what smoothing did: measured − smoothed θ per angle (deg), each named with its angle's cutoff
    residuals = plots["smoothing"]["traces"]
    k = expected["kinematics"]
    filt = expected["processing"]["filter"]
    cutoffs = filt.get("cutoff_hz") or filt["equivalent_cutoff_hz"]
    for j, trace in enumerate(residuals):
        assert trace["y"] == pytest.approx([math.degrees(a - b) for a, b in zip(k[f"theta{j + 1}_raw"],
                                                                               k[f"theta{j + 1}"], strict=True)],
                                           rel=1e-9, abs=1e-12)
        assert f"{cutoffs[j]:.3g} Hz" in trace["name"], trace["name"]
    assert "Cutoff chosen per angle" in page.locator('[data-note="smoothing"]').inner_text()
    assert_cursor_colour_unused(page)

    # the neck's and the lower back's moments against their strengths (the defaults), with the 100 % line
    strength = plots["strength"]["traces"]
    assert strength[0]["y"] == expected["strength_pct"]["cervicothoracic"]
    assert strength[1]["y"] == expected["strength_pct"]["lumbosacral"]
    assert strength[2]["name"].startswith("100 %") and set(strength[2]["y"]) == {100}
    inertial = plots["parts-F2"]["traces"][0]
    assert inertial["name"] == "inertial" and inertial["y"] == expected["components"]["inertial"]["F2"]

    # edge frames at both ends and the filled gap are shaded, on every plot
    shapes = plots["moments"]["shapes"]
    assert [s["name"] for s in shapes].count("edge") == 2
    gap = [s for s in shapes if s["name"] == "interpolated"]
    t = expected["time"]
    assert len(gap) == 1 and gap[0]["x0"] < t[GAP_ROWS[0]] < t[GAP_ROWS[1]] < gap[0]["x1"]
    assert all(p["shapes"] == shapes for p in plots.values())

    # zooming one plot's time axis zooms them all
    page.evaluate("() => Plotly.relayout(document.querySelector('[data-plot=forces]'), {'xaxis.range': [0.5, 1.5]})")
    page.wait_for_function("() => [...document.querySelectorAll('.plot')].every(d => d.layout.xaxis.range[0] === 0.5)")

    # the CSV download is the API's CSV, and its values are the JSON answer's
    table = csv_columns(download(page, "CSV of this file").decode())
    assert table["F1_Nm"] == expected["F1"] and table["theta3_raw_rad"] == expected["kinematics"]["theta3_raw"]
    assert table["interpolated"] == [float(v) for v in expected["kinematics"]["interpolated"]]

    # the request document repeats the run through the API, byte for byte
    doc = json.loads(download(page, "The request (JSON)"))
    (request,) = doc["requests"]
    assert request["files"] == ["trial_points.csv"] and request["options"] == options
    assert request["accept"] == "text/csv" and "--form-string" in request["curl"]
    again = httpx.post(server + "/v1/inverse-dynamics/files", files=[("files", ("trial_points.csv", data))],
                       data={"options": json.dumps(request["options"])}, headers={"Accept": "text/csv"})
    assert csv_columns(again.text) == table

    # the subject form offers the sex and each joint's strength, with the default used and its sd
    flexion = page.locator('[data-pointer="/subject/strength/cervicothoracic/flexion"]')
    hint = page.locator("#" + flexion.get_attribute("aria-describedby"))
    assert hint.text_content().startswith("30 ± 6 N·m") and flexion.get_attribute("placeholder") == "30"
    lumbar = page.locator('[data-pointer="/subject/strength/lumbosacral/extension"]')
    lumbar_hint = page.locator("#" + lumbar.get_attribute("aria-describedby")).text_content()
    assert lumbar_hint.startswith("289.5 ± 81 N·m") and "default for both sexes" in lumbar_hint, lumbar_hint
    assert lumbar.get_attribute("placeholder") == "289.5"  # 3.86 ± 1.08 N·m/kg × the default 75 kg
    assert page.locator('select[data-pointer="/subject/sex"] option').all_inner_texts() == ["not given", "male",
                                                                                            "female"]

    # the model of the subject is shown as tables from POST /v1/model
    model = httpx.post(server + "/v1/model", json={"subject": {}}).json()
    panel = page.locator("#model-view")
    assert "unstable upright" in panel.inner_text()
    m0 = panel.locator("table.matrix").first
    assert m0.locator("caption").inner_text().startswith("M0")
    assert m0.locator("tbody td").first.inner_text() == f"{model['M0'][0][0]:.4g}"


@pytest.mark.browser
def test_a_malformed_file_is_explained_and_the_rest_of_the_batch_still_computes(open_page, screenshot) -> None:
    page = open_page()
    short = angles_csv(("trunk_deg", "neck_deg", "head_deg"), frames=6)
    add_files(page, upload("angles.csv", angles_csv()))
    drop(page, "broken.csv", broken_csv().decode())  # dropped on the zone, as from a file manager
    add_files(page, upload("short.csv", short))

    problem = card(page, "broken.csv").get_by_role("alert")
    assert "Unreadable file" in problem.inner_text()
    assert "broken.csv, line 5, column 3: expected a number, found 'abc'" in problem.inner_text()
    short_card = card(page, "short.csv")  # its columns are suggested by the service: prefilled
    assert [short_card.get_by_label(f"θ{i} ").input_value() for i in (1, 2, 3)] == ["2", "3", "4"]
    map_angle_columns(page, "angles.csv")
    short_card.get_by_label("Angle unit").select_option("deg")
    # whittaker_order "auto" smooths a clip of 6 frames at order 2; order 4, given, needs 10 and refuses it
    page.locator("details.disclosure summary").filter(has_text="Advanced processing").click()
    page.get_by_label("Whittaker difference order").select_option("4")
    compute(page)
    screenshot(page, "batch_with_errors")

    results = page.locator("#results")
    assert results.locator(".status-list li.ok").all_inner_texts()[0].startswith("angles.csv: 120 frames")
    failed = results.locator(".status-list li.failed")
    assert failed.count() == 2
    assert "setting processing › whittaker_order" in failed.filter(has_text="short.csv").inner_text()
    assert "could not be read" in failed.filter(has_text="broken.csv").inner_text()
    assert len(page.evaluate(PLOTS_JS)) == len(PLOT_TRACES)

    archive = zipfile.ZipFile(io.BytesIO(download(page, "ZIP of every file")))
    manifest = json.loads(archive.read("manifest.json"))["files"]
    assert [(m["filename"], m["status"]) for m in manifest] == [
        ("angles.csv", "ok"), ("broken.csv", "error"), ("short.csv", "error")]
    broken = json.loads(archive.read(manifest[1]["member"]))
    assert broken["errors"][0]["line"] == 5 and broken["errors"][0]["column"] == 3
    assert "F1_Nm" in archive.read(manifest[0]["member"]).decode()


@pytest.mark.browser
def test_files_mapped_differently_still_make_one_zip_and_one_request(open_page, server) -> None:
    """The same movement in two files whose columns are in different orders: each mapped in its own
    card, one ZIP and one repeatable request (per_file) for both, and the same forces from each."""
    page = open_page()
    permuted = "\n".join(",".join(row[i] for i in (0, 3, 1, 2)) for row in
                         (line.split(",") for line in angles_csv().decode().splitlines())) + "\n"
    add_files(page, upload("a.csv", angles_csv()), upload("b.csv", permuted.encode()))
    map_angle_columns(page, "a.csv")
    b = card(page, "b.csv")
    for label, column in (("θ1 trunk", "3"), ("θ2 neck", "4"), ("θ3 head", "2")):
        b.get_by_label(label).select_option(column)
    b.get_by_label("Angle unit").select_option("deg")
    compute(page)

    doc = json.loads(download(page, "The request (JSON)"))
    (request,) = doc["requests"]
    assert request["files"] == ["a.csv", "b.csv"] and request["accept"] == "application/zip"
    per_file = request["options"]["per_file"]
    assert [entry["columns"] for entry in per_file] == [{"theta1": 2, "theta2": 3, "theta3": 4},
                                                       {"theta1": 3, "theta2": 4, "theta3": 2}]
    archive = zipfile.ZipFile(io.BytesIO(download(page, "ZIP of every file")))
    manifest = json.loads(archive.read("manifest.json"))["files"]
    assert [(m["filename"], m["status"]) for m in manifest] == [("a.csv", "ok"), ("b.csv", "ok")]
    tables = [csv_columns(archive.read(m["member"]).decode()) for m in manifest]
    assert tables[0]["F1_Nm"] == tables[1]["F1_Nm"] and tables[0]["F3_Nm"] == tables[1]["F3_Nm"]
    again = httpx.post(server + "/v1/inverse-dynamics/files", headers={"Accept": "application/zip"},
                       files=[("files", ("a.csv", angles_csv())), ("files", ("b.csv", permuted.encode()))],
                       data={"options": json.dumps(request["options"])})
    repeated = zipfile.ZipFile(io.BytesIO(again.content))
    assert [csv_columns(repeated.read(m["member"]).decode()) for m in manifest] == tables


@pytest.mark.browser
def test_a_long_recording_is_drawn_from_its_extremes(open_page, server, screenshot) -> None:
    """30,000 frames: every line is thinned to the minimum and maximum of each time bucket, so the
    page stays responsive and every peak is still drawn; a note says so."""
    page = open_page()
    frames = 30_000
    data = angles_csv(frames=frames)
    add_files(page, upload("long.csv", data))
    map_angle_columns(page, "long.csv")
    compute(page)
    plots = {p["id"]: p for p in page.evaluate(PLOTS_JS)}
    assert all(len(t["x"]) == len(t["y"]) <= 4000 for p in plots.values() for t in p["traces"])
    expected = api_result(server, "long.csv", data, {"columns": {"theta1": 2, "theta2": 3, "theta3": 4},
                                                     "angle_unit": "deg", "convention": "absolute"})
    for i, f in enumerate(("F1", "F2", "F3")):
        drawn = plots["forces"]["traces"][i]
        assert max(drawn["y"]) == max(expected[f]) and min(drawn["y"]) == min(expected[f])
        assert drawn["x"] == sorted(drawn["x"]) and set(drawn["y"]) <= set(expected[f])
    assert f"{frames} frames" in page.locator("#results .note.thinned").inner_text()
    screenshot(page, "long_recording")


@pytest.mark.browser
def test_a_hostile_file_name_stays_text(open_page) -> None:
    page = open_page()
    name = "<img src=x onerror=window.__pwned=1>.csv"  # no quotes: browsers send " in a file name as %22
    add_files(page, upload(name, angles_csv(("trunk_deg", "neck_deg", "head_deg"))))
    compute(page)
    assert page.evaluate("() => window.__pwned") is None
    assert page.locator("main img").count() == 0
    assert card(page, name).get_by_role("heading").inner_text() == name
    assert page.locator(".status-list li.ok strong").inner_text() == name
    assert f"files=@\"{name}\"" in page.locator("pre.curl").text_content()


@pytest.mark.browser
def test_the_drop_zone_lists_the_formats_the_service_reads(open_page, server) -> None:
    """The list comes from GET /v1/formats (the reader registry): every extension of a format read, none of
    a refused one."""
    page = open_page()
    formats = httpx.get(f"{server}/v1/formats").json()["inputs"]
    text = page.locator("#drop-formats")
    text.filter(has_text="recognised by their content").wait_for()
    listed = text.inner_text().split(":")[0].split(", ")
    assert listed == list(dict.fromkeys(e for f in formats if f["supported"] for e in f["extensions"]))
    assert ".zip" not in listed and ".html" not in listed


@pytest.mark.browser
def test_phone_width_has_no_horizontal_scrolling(open_page, screenshot) -> None:
    page = open_page(390, 844)
    assert no_horizontal_scroll(page)
    add_files(page, upload("trial_points.csv", trajectory_csv()), upload("broken.csv", broken_csv()))
    map_landmarks(page, "trial_points.csv")
    page.locator("details.disclosure summary").filter(has_text="Segment overrides").click()
    page.locator("details.disclosure summary").filter(has_text="Advanced processing").click()
    assert no_horizontal_scroll(page)
    screenshot(page, "phone_files")
    compute(page)
    assert no_horizontal_scroll(page)
    widths = page.evaluate("() => [...document.querySelectorAll('.plot')].map(d => d.getBoundingClientRect().right)")
    assert len(widths) == len(PLOT_TRACES) and max(widths) <= 390
    screenshot(page, "phone_results")


def tab_to(page: Any, condition: str, limit: int = 120) -> None:
    """Press Tab until `condition` (a JS expression about `document.activeElement`) holds."""
    for _ in range(limit):
        page.keyboard.press("Tab")
        if page.evaluate(f"() => {{ const e = document.activeElement; return Boolean({condition}); }}"):
            return
    raise AssertionError(f"Tab never reached {condition}")


@pytest.mark.browser
def test_keyboard_only_flow(open_page, screenshot) -> None:
    page = open_page()
    # answer the file picker; listening before any key is pressed lets Playwright intercept it in time
    page.on("filechooser", lambda chooser: chooser.set_files(upload("angles.csv", angles_csv())))
    tab_to(page, "e.id === 'drop-zone'")
    outline = page.evaluate("() => getComputedStyle(document.activeElement).outlineStyle + ' ' + "
                            "getComputedStyle(document.activeElement).outlineWidth")
    assert outline.startswith("solid") and float(re.findall(r"[\d.]+", outline)[0]) >= 2
    page.keyboard.press("Enter")
    card(page, "angles.csv").wait_for()

    for i in (1, 2, 3):  # one ArrowDown from "Choose a column…": the columns already taken are skipped
        tab_to(page, f"e.getAttribute('aria-label') === 'θ{i} {('trunk', 'neck', 'head')[i - 1]} column'")
        page.keyboard.press("ArrowDown")
    page.keyboard.press("Tab")
    page.keyboard.press("ArrowDown")  # degrees
    c = card(page, "angles.csv")
    assert [c.get_by_label(f"θ{i} ").input_value() for i in (1, 2, 3)] == ["2", "3", "4"]
    assert c.get_by_label("Angle unit").input_value() == "deg"

    tab_to(page, "e.textContent === 'Advanced processing'")
    page.keyboard.press("Enter")
    assert page.locator("details", has_text="Advanced processing").evaluate("d => d.open")
    tab_to(page, "e.id === 'run'")
    screenshot(page, "keyboard_focus")
    page.keyboard.press("Space")
    page.wait_for_selector('.plot[data-plot="parts-F3"] .main-svg')
    assert page.evaluate("() => document.activeElement.id") == "results-h"

    tab_to(page, "e.closest('.time-window') && e.closest('.field')?.textContent.startsWith('From')")
    page.keyboard.type("0.5")
    page.keyboard.press("Tab")
    page.keyboard.type("1,5")  # a decimal comma is read too
    page.keyboard.press("Enter")
    page.wait_for_function("() => [...document.querySelectorAll('.plot')].every(d => d.layout.xaxis.range[1] === 1.5)")


# --- routes (no browser needed) ----------------------------------------------------------------

def raw_get(server: str, path: str) -> tuple[int, str, bytes]:
    """GET `path` exactly as written: no client-side normalisation of `..` or `%2e`."""
    parts = urlsplit(server)
    conn = http.client.HTTPConnection(parts.hostname, parts.port, timeout=10)
    try:
        conn.request("GET", path)
        r = conn.getresponse()
        return r.status, r.getheader("content-type", ""), r.read()
    finally:
        conn.close()


@pytest.mark.server
@pytest.mark.parametrize("path", [
    "/static/nope.js", "/static/../service/app.py", "/static/%2e%2e/app.py", "/static/%2e%2e/%2e%2e/pyproject.toml",
    "/static/js/../../routes/page.py", "/static//etc/passwd", "/static/%2fetc%2fpasswd", "/static/js",
    "/static/", "/vendor/plotly.js", "/static/..%5capp.py",
])
def test_unknown_or_escaping_static_paths_are_the_service_404(server, path) -> None:
    status, media_type, body = raw_get(server, path)
    assert status == 404 and media_type == "application/problem+json"
    assert json.loads(body)["type"] == "urn:hns:problem:not-found"


@pytest.mark.server
def test_the_page_and_its_assets_come_from_the_service(server) -> None:
    page = httpx.get(server + "/")
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    assert "script-src 'self'" in page.headers["content-security-policy"]
    refs = re.findall(r'(?:src|href)="([^"]+)"', page.text)
    assert refs and all(ref.startswith(("/", "#")) and not ref.startswith("//") for ref in refs)
    for ref in (r for r in refs if r.startswith(("/static/", "/vendor/"))):
        asset = httpx.get(server + ref)
        assert asset.status_code == 200, ref
    module = httpx.get(server + "/static/js/app.js")
    assert module.headers["content-type"].startswith("text/javascript")
    plotly = httpx.get(server + "/vendor/plotly.min.js")
    assert plotly.headers["content-type"].startswith("text/javascript") and b"plotly.js" in plotly.content[:200]
    again = httpx.get(server + "/vendor/plotly.min.js", headers={"If-None-Match": plotly.headers["etag"]})
    assert again.status_code == 304 and not again.content  # a reload does not fetch 4.8 MB again
    paths = httpx.get(server + "/openapi.json").json()["paths"]
    assert not [p for p in paths if p == "/" or p.startswith(("/static", "/vendor"))]  # not part of the API


@pytest.mark.browser
def test_the_api_reference_renders_offline(open_page, screenshot) -> None:
    """/docs is Swagger UI with its assets served by the service: no CDN (the fixture fails the test
    on any request that leaves the service)."""
    page = open_page()
    page.goto(page.url.rstrip("/") + "/docs")
    page.wait_for_selector(".swagger-ui .opblock-summary-path")
    paths = page.locator(".swagger-ui .opblock-summary-path").all_inner_texts()
    assert {"/v1/inverse-dynamics", "/v1/inverse-dynamics/files", "/v1/inspect", "/v1/model"} <= {
        p.strip().replace("\u200b", "") for p in paths}
    screenshot(page, "api_reference")


@pytest.mark.browser
def test_forces_and_moments_are_shaded_with_their_uncertainty(open_page, server, screenshot) -> None:
    """F and the joint moments carry F ± 1.96 sd bands from the answer's uncertainty, the sentence that
    says what a band means, and a choice of the parts shaded (no band: the band traces go)."""
    page = open_page()
    data = angles_csv()
    add_files(page, upload("angles.csv", data))
    map_angle_columns(page, "angles.csv")
    compute(page)
    options = {"columns": {"theta1": 2, "theta2": 3, "theta3": 4}, "angle_unit": "deg", "convention": "absolute"}
    expected = api_result(server, "angles.csv", data, options)
    band_js = """id => [...document.querySelector(`[data-plot=${id}]`).data].map(t => ({
        name: t.name, y: t.y, fill: t.fill || null}))"""
    traces = page.evaluate(band_js, "forces")
    assert len(traces) == 9
    lower, upper = traces[3], traces[4]
    assert upper["fill"] == "tonexty" and lower["fill"] is None
    half = [1.96 * v for v in expected["F1_sd"]]
    assert upper["y"] == pytest.approx([f + h for f, h in zip(expected["F1"], half)], rel=1e-12, abs=1e-12)
    assert lower["y"] == pytest.approx([f - h for f, h in zip(expected["F1"], half)], rel=1e-12, abs=1e-12)
    moments = page.evaluate(band_js, "moments")
    tau = expected["joint_moments"]["lumbosacral"]
    tau_half = [1.96 * v for v in expected["joint_moments_sd"]["lumbosacral"]]
    assert moments[4]["y"] == pytest.approx([a + b for a, b in zip(tau, tau_half)], rel=1e-12, abs=1e-12)
    sentence = page.locator("[data-plot=forces]").locator("xpath=ancestor::figure").locator(".band-note")
    assert "about 95 % of frames" in sentence.inner_text() and "not in it" in sentence.inner_text()
    screenshot(page, "uncertainty_bands")
    # the noise part alone: the band is 1.96 × the noise sd
    page.get_by_label("Parts of the uncertainty shaded").select_option("noise")
    page.wait_for_function("() => document.querySelector('[data-plot=forces]').dataset.band === 'noise'")
    noise = page.evaluate(band_js, "forces")[4]["y"]
    noise_half = [1.96 * v for v in expected["uncertainty"]["noise"]["F1"]]
    assert noise == pytest.approx([f + h for f, h in zip(expected["F1"], noise_half)], rel=1e-12, abs=1e-12)
    page.get_by_label("Parts of the uncertainty shaded").select_option("")
    page.wait_for_function("() => document.querySelector('[data-plot=forces]').dataset.band === ''")
    assert len(page.evaluate(band_js, "forces")) == 3 and len(page.evaluate(band_js, "moments")) == 3


@pytest.mark.browser
def test_the_figure_uses_the_measured_lengths_in_the_unit_given(open_page, server) -> None:
    """Issue 18, item 7: with length_unit chosen for points whose file states none, the stick figure draws the
    lengths measured in the file, converted from that unit, not the model's."""
    page = open_page()
    data = trajectory_csv()
    add_files(page, upload("trial_points.csv", data))
    map_landmarks(page, "trial_points.csv")
    card(page, "trial_points.csv").get_by_label("Length unit of the points").select_option("cm")
    compute(page)
    expected = api_result(server, "trial_points.csv", data, {"landmarks": LANDMARKS, "facing": "right",
                                                              "length_unit": "cm"})
    measured = expected["input"]["source"]["segment_lengths"]
    chain = page.locator(".chain-panel").inner_text()
    assert "measured in the file (median over the recording, cm converted to m)" in chain, chain
    drawn = page.evaluate("""() => [...document.querySelectorAll('.figure-svg [data-joint]')].map(
        n => [Number(n.dataset.x), Number(n.dataset.y)])""")
    lengths = [math.dist(drawn[j], drawn[j + 1]) for j in range(3)]
    assert lengths == pytest.approx([measured[s] / 100 for s in ("trunk", "neck", "head")], rel=1e-9)


@pytest.mark.browser
def test_moments_normalised_to_body_size_are_plotted_in_the_answers_unit(open_page, server) -> None:
    """Issue 18, item 5 on the page: the Model panel's `normalise` is sent; the plots draw the answer's
    normalised values and name their unit (BW·h for moments, BW for the base force), and the live view draws
    the offline F back in N·m (× the divisor the answer echoes) beside the stream's, which does not normalise."""
    page = open_page()
    data = angles_csv()
    add_files(page, upload("angles.csv", data))
    map_angle_columns(page, "angles.csv")
    page.get_by_label("Normalise to body size").select_option("mass_height")
    compute(page)
    options = {"columns": {"theta1": 2, "theta2": 3, "theta3": 4}, "angle_unit": "deg", "convention": "absolute"}
    plain = api_result(server, "angles.csv", data, options)
    scaled = api_result(server, "angles.csv", data, {**options, "normalise": "mass_height"})
    divisor = scaled["normalisation"]["moment_divisor"]
    subject = plain["subject"]
    assert divisor == pytest.approx(subject["mass"] * subject["gravity"] * subject["height"], rel=1e-12)
    plot_js = """id => { const d = document.querySelector(`[data-plot=${id}]`); return {
        title: d.layout.yaxis.title.text, traces: d.data.map(t => ({name: t.name, y: Array.from(t.y)}))}; }"""
    forces = page.evaluate(plot_js, "forces")
    assert forces["title"] == "F (BW·h)"
    f1 = next(t["y"] for t in forces["traces"] if t["name"].startswith("F1"))
    assert f1 == pytest.approx(scaled["F1"], rel=1e-12, abs=1e-15)
    assert f1 == pytest.approx([v / divisor for v in plain["F1"]], rel=1e-9, abs=1e-12)
    moments = page.evaluate(plot_js, "moments")
    assert moments["title"] == "moment (BW·h)"
    assert page.evaluate(plot_js, "base-force")["title"] == "force (BW)"
    assert page.evaluate(plot_js, "parts-F2")["title"] == "F2 (BW·h)"
    # the live view's offline trace is in N·m again, as the stream's answers are
    live = page.locator("section.live")
    live.get_by_label("Speed").select_option("4")
    live.get_by_role("button", name="Stream it live").click()
    live.locator(".status").filter(has_text="Done: 120 of 120 frames answered").wait_for(timeout=60_000)
    drawn = page.evaluate("""() => { const d = document.querySelector('.live-plot'); return {
        title: d.layout.yaxis.title.text, y: d.data.map(t => Array.from(t.y))}; }""")
    assert drawn["title"] == "N·m"
    assert drawn["y"][3] == pytest.approx([v * divisor for v in scaled["F1"]], rel=1e-12, abs=1e-12)
    assert drawn["y"][3] == pytest.approx(plain["F1"], rel=1e-9, abs=1e-9)
