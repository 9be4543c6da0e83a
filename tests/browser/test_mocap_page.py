"""The page with motion-capture and OpenSim files (C3D, TRC, .mot) and the parts built for them:
what a file can supply said on its card, 3-D markers mapped (one or several per landmark), the
stick figure of the mapped chain linked to the plots, every note beside it, the base's plots, the
OpenSim .sto download and ZIPs of .sto tables. Every expectation is computed from the API's own
answer to the same request."""

from __future__ import annotations

import io
import json
import math
import zipfile
from typing import Any

import httpx
import pytest

from tests import mocap_fixtures as mocap
from tests.browser.test_page import LANDMARKS as TRAJECTORY_LANDMARKS
from tests.browser.test_page import (
    PLOTS_JS,
    add_files,
    angles_csv,
    assert_cursor_colour_unused,
    card,
    compute,
    download,
    trajectory_csv,
)

STO = "application/vnd.opensim.sto"
TO_METRES = {"m": 1.0, "cm": 0.01, "mm": 0.001}

#: The joints the figure draws, bottom to top, and the mapping labels of the card.
JOINTS = ("base", "c7", "head_joint", "vertex")
LABELS = {"base": "Base of the trunk", "c7": "C7", "head_joint": "Head–neck joint", "vertex": "Vertex"}

FIGURE_JS = """() => {
    const svg = document.querySelector('.figure-svg');
    return {frame: Number(svg.dataset.frame), time: Number(svg.dataset.time), angles: svg.dataset.angles,
            joints: [...svg.querySelectorAll('[data-joint]')].map(c => ({
                joint: c.dataset.joint, x: Number(c.dataset.x), y: Number(c.dataset.y),
                cx: Number(c.getAttribute('cx')), cy: Number(c.getAttribute('cy'))})),
            segments: [...svg.querySelectorAll('[data-segment]')].map(l => ['x1', 'y1', 'x2', 'y2'].map(
                a => Number(l.getAttribute(a))))};
}"""

#: Each plot's cursor line: its time, and where it is against where the plot's axis puts that time.
CURSORS_JS = """() => [...document.querySelectorAll('.plot')].map(d => {
    const c = d.parentElement.querySelector('.plot-cursor'), ax = d._fullLayout.xaxis;
    return {time: Number(c.dataset.time), hidden: c.hidden, left: parseFloat(c.style.left),
            expected: ax._offset + ax.l2p(Number(c.dataset.time))};
})"""


def upload(name: str, data: bytes) -> dict[str, Any]:
    return {"name": name, "mimeType": "application/octet-stream", "buffer": data}


def api(server: str, files: list[tuple[str, bytes]], options: dict[str, Any], accept: str = "application/json"
        ) -> httpx.Response:
    r = httpx.post(server + "/v1/inverse-dynamics/files", files=[("files", f) for f in files],
                   data={"options": json.dumps(options)}, headers={"Accept": accept}, timeout=60)
    r.raise_for_status()
    return r


def api_result(server: str, name: str, data: bytes, options: dict[str, Any]) -> dict[str, Any]:
    outcome = api(server, [(name, data)], options).json()["files"][0]
    assert outcome["status"] == "ok", outcome
    return outcome["result"]


def expected_chain(result: dict[str, Any], i: int, *, raw: bool = True) -> list[tuple[float, float]]:
    """The joints the angles imply at frame i: segment j from its lower end by L_j (sin θ_j, cos θ_j),
    with the file's measured lengths (in metres when the unit is known), else the subject's, and the
    base on its trajectory when it moves, else at 0."""
    k = result["kinematics"]
    source = result["input"]["source"]
    suffix = "_raw" if raw else ""
    measured = source.get("segment_lengths")
    if measured:
        lengths = [measured.get(a, measured.get(b)) for a, b in (("trunk", "theta1"), ("neck", "theta2"),
                                                                  ("head", "theta3"))]
        unit = (source.get("sagittal") or {}).get("length_unit") or source["length_units"][0]
        lengths = [L * TO_METRES.get(unit, 1.0) for L in lengths]
    else:
        lengths = [result["subject"][s]["length"] for s in ("trunk", "neck", "head")]
    x, y = (k[f"base_x{suffix}"][i], k[f"base_y{suffix}"][i]) if "base_x" in k else (0.0, 0.0)
    joints = [(x, y)]
    for j in range(3):
        theta = k[f"theta{j + 1}{suffix}"][i]
        x, y = x + lengths[j] * math.sin(theta), y + lengths[j] * math.cos(theta)
        joints.append((x, y))
    return joints


def assert_figure_at(page: Any, result: dict[str, Any], i: int) -> None:
    """The figure shows frame i, and its four joints (their SVG coordinates and data attributes) are
    where the JSON answer's angles put them."""
    fig = page.evaluate(FIGURE_JS)
    assert fig["frame"] == i and fig["time"] == result["time"][i]
    assert [j["joint"] for j in fig["joints"]] == list(JOINTS)
    for drawn, (x, y) in zip(fig["joints"], expected_chain(result, i, raw=fig["angles"] == "raw")):
        assert drawn["x"] == pytest.approx(x, rel=1e-9, abs=1e-12)
        assert drawn["y"] == pytest.approx(y, rel=1e-9, abs=1e-12)
        assert (drawn["cx"], drawn["cy"]) == pytest.approx((x, -y), rel=1e-9, abs=1e-12)  # y up on screen
    ends = [(j["cx"], j["cy"]) for j in fig["joints"]]
    expected_segments = [v for j in range(3) for v in (*ends[j], *ends[j + 1])]
    assert [v for s in fig["segments"] for v in s] == pytest.approx(expected_segments)


def set_slider(page: Any, i: int) -> None:
    slider = page.locator(".frame-slider")
    slider.fill(str(i))
    page.wait_for_function(f"() => document.querySelector('.figure-svg').dataset.frame === '{i}'")


def wait_for_cursor(page: Any, t: float) -> None:
    """Every plot's cursor line stands at time t, drawn where the plot's time axis puts t."""
    page.wait_for_function(f"() => [...document.querySelectorAll('.plot-cursor')].every(c => "
                           f"c.dataset.time === String({t!r}))")
    cursors = page.evaluate(CURSORS_JS)
    assert len(cursors) == len(page.evaluate(PLOTS_JS))
    for c in cursors:
        assert c["time"] == t and not c["hidden"] and c["left"] == pytest.approx(c["expected"], abs=0.01)


def hover_plot_at(page: Any, plot: str, t: float) -> None:
    """Move the real mouse over plot `plot` at time t."""
    div = page.locator(f'.plot[data-plot="{plot}"]')
    div.scroll_into_view_if_needed()
    x, y = page.evaluate("""([id, t]) => {
        const d = document.querySelector(`.plot[data-plot="${id}"]`);
        const r = d.getBoundingClientRect(), L = d._fullLayout;
        return [r.left + L._size.l + L.xaxis.l2p(t), r.top + L._size.t + L._size.h / 2];
    }""", [plot, t])
    page.mouse.move(x, y)


def notes_shown(page: Any) -> list[str]:
    return page.evaluate("() => [...document.querySelectorAll('.notes-list li')].map(li => li.lastChild.textContent)")


def plots(page: Any) -> dict[str, Any]:
    return {p["id"]: p for p in page.evaluate(PLOTS_JS)}


@pytest.mark.browser
def test_c3d_with_its_suggested_mapping_computes_and_draws_the_chain(open_page, server, screenshot) -> None:
    page = open_page()
    data = mocap.c3d_bytes()
    add_files(page, upload("walk.c3d", data))
    c = card(page, "walk.c3d")
    facts = c.locator(".figures").inner_text()
    assert "C3D" in facts and "100 Hz" in facts and "mm" in facts and "+z" in facts and "3-D markers" in facts
    assert "Four landmarks: yes" in c.locator('[data-supplies="landmarks"]').inner_text()
    assert "Three angles (θ1–θ3): no" in c.locator('[data-supplies="angles"]').inner_text()
    # prefilled from `suggested`: a list is a multi-selection (the mean of those markers)
    for key, names in mocap.LANDMARKS.items():
        chosen = c.get_by_label(LABELS[key], exact=False).first.evaluate(
            "s => [...s.selectedOptions].map(o => o.value)")
        assert chosen == ([names] if isinstance(names, str) else names)
    assert "mean of both tragi" in c.inner_text()
    assert c.get_by_label("Forward (the way the subject faces)").input_value() == "auto"
    compute(page)
    screenshot(page, "c3d_results")

    options = {"landmarks": mocap.LANDMARKS}
    expected = api_result(server, "walk.c3d", data, options)
    assert expected["input"]["base"] == "positions"
    drawn = plots(page)
    assert [t["y"] for t in drawn["forces"]["traces"][:3]] == [expected["F1"], expected["F2"], expected["F3"]]
    # the base: its force, its trajectory, and its part of each F with the other parts
    assert [t["y"] for t in drawn["base-force"]["traces"]] == [expected["base_force_x"], expected["base_force_y"]]
    k = expected["kinematics"]
    assert [t["y"] for t in drawn["base-motion"]["traces"]] == [k["base_x"], k["base_x_raw"], k["base_y"],
                                                                k["base_y_raw"]]
    parts = {t["name"]: t["y"] for t in drawn["parts-F1"]["traces"]}
    assert parts["base"] == expected["components"]["base"]["F1"]
    assert_cursor_colour_unused(page)  # the base's part is drawn: the cursor once had its orange
    assert set(parts) == {"inertial", "coriolis", "gravity", "spring", "base", "F1 total"}

    # the figure, first at frame 0, then where the slider puts it; the slider moves every plot's cursor
    assert_figure_at(page, expected, 0)
    wait_for_cursor(page, expected["time"][0])
    set_slider(page, 137)
    assert_figure_at(page, expected, 137)
    wait_for_cursor(page, expected["time"][137])
    assert "frame 137 of 0–199" in page.locator(".figure-readout").inner_text()
    assert "1.37" in page.locator(".figure-readout").inner_text()
    # the smoothed angles instead of the raw ones
    page.get_by_label("Angles drawn").select_option("smoothed")
    page.wait_for_function("() => document.querySelector('.figure-svg').dataset.angles === 'smoothed'")
    assert_figure_at(page, expected, 137)
    page.get_by_label("Angles drawn").select_option("raw")

    # hovering a plot moves the figure to the frame under the pointer
    hover_plot_at(page, "forces", expected["time"][61])
    page.wait_for_function("() => document.querySelector('.figure-svg').dataset.frame === '61'")
    assert_figure_at(page, expected, 61)
    page.mouse.move(0, 0)

    # play advances the frame; pause stops it
    page.locator(".figure-svg").scroll_into_view_if_needed()
    set_slider(page, 0)
    page.get_by_role("button", name="Play").click()
    page.wait_for_function("() => Number(document.querySelector('.figure-svg').dataset.frame) > 5")
    page.get_by_role("button", name="Pause").click()
    stopped = page.evaluate(FIGURE_JS)["frame"]
    assert page.get_by_role("button", name="Play").get_attribute("aria-pressed") == "false"
    assert_figure_at(page, expected, stopped)
    wait_for_cursor(page, expected["time"][stopped])

    # every note of every stage, in order, beside the figure; the 3-D projection is stated
    assert notes_shown(page) == expected["notes"]
    chain = page.locator(".chain-panel").inner_text()
    assert "projected into the sagittal plane" in chain and "forward (0.866, 0.5, 0)" in chain
    assert "trunk 0.504, neck 0.091, head 0.2275 m" in chain  # the measured median lengths, mm converted to m

    # the OpenSim Storage download is the API's, byte for byte
    assert download(page, "OpenSim .sto of this file") == api(server, [("walk.c3d", data)], options, STO).content


@pytest.mark.browser
def test_trc_with_a_given_forward_and_a_mot_in_one_batch(open_page, server) -> None:
    page = open_page()
    trc, mot = mocap.trc_bytes(), mocap.mot_bytes()
    add_files(page, upload("trial.trc", trc), upload("angles.mot", mot))
    t = card(page, "trial.trc")
    assert "+y" in t.locator(".figures").inner_text() and "OpenSim marker file" in t.locator(".figures").inner_text()
    forward, _, _ = mocap.lab_axes("y")
    t.get_by_label("Forward (the way the subject faces)").select_option("vector")
    forward = [float(v) for v in forward]
    t.get_by_label("Forward as three numbers").fill(" ".join(repr(v) for v in forward))
    t.get_by_label("Motion of the base").select_option("fixed")
    m = card(page, "angles.mot")
    assert "angles: degrees (°)" in m.locator(".figures").inner_text()
    assert "Four landmarks: no" in m.locator('[data-supplies="landmarks"]').inner_text()
    assert [m.get_by_label(f"θ{i} ").input_value() for i in (1, 2, 3)] == ["2", "3", "4"]
    compute(page)

    trc_options = {"landmarks": mocap.LANDMARKS, "forward": forward, "base_motion": "fixed"}
    trc_result = api_result(server, "trial.trc", trc, trc_options)
    assert "forward: (0.866, 0, -0.5) (given)" in " ".join(trc_result["notes"])
    drawn = plots(page)
    assert [t["y"] for t in drawn["forces"]["traces"][:3]] == [trc_result["F1"], trc_result["F2"], trc_result["F3"]]
    assert "base-motion" not in drawn and "base" not in {t["name"] for t in drawn["parts-F2"]["traces"]}
    set_slider(page, 50)
    assert_figure_at(page, trc_result, 50)
    fig = page.evaluate(FIGURE_JS)
    assert (fig["joints"][0]["x"], fig["joints"][0]["y"]) == (0, 0)  # a fixed base
    assert notes_shown(page) == trc_result["notes"]

    page.get_by_label("Show the results of").select_option(label="angles.mot")
    page.wait_for_function("() => document.querySelector('.result-notes h3').textContent.endsWith('angles.mot')")
    mot_result = api_result(server, "angles.mot", mot,
                            {"columns": {"theta1": 2, "theta2": 3, "theta3": 4}, "convention": "absolute"})
    forces = plots(page)["forces"]["traces"][:3]  # the lines (their bands follow)
    assert [t["y"] for t in forces] == [mot_result["F1"], mot_result["F2"], mot_result["F3"]]
    set_slider(page, 199)
    assert_figure_at(page, mot_result, 199)  # angle columns: the subject's segment lengths
    assert "the subject's segment lengths" in page.locator(".chain-panel").inner_text()
    assert notes_shown(page) == mot_result["notes"]

    # a ZIP of OpenSim Storage tables, equal to the API's
    page.get_by_label("Tables in the ZIP").select_option("sto")
    archive = zipfile.ZipFile(io.BytesIO(download(page, "ZIP of every file")))
    request = json.loads(download(page, "The request (JSON)"))["requests"][0]["options"]
    again = zipfile.ZipFile(io.BytesIO(api(server, [("trial.trc", trc), ("angles.mot", mot)],
                                           {**request, "table_format": "sto"}, "application/zip").content))
    names = archive.namelist()
    assert names == again.namelist() and [n for n in names if n.endswith(".sto")] == ["01_trial.sto", "02_angles.sto"]
    assert all(archive.read(n) == again.read(n) for n in names)


@pytest.mark.browser
def test_a_trajectory_with_base_and_c7_swapped_says_the_trunk_points_down_beside_the_figure(open_page, server,
                                                                                            screenshot) -> None:
    page = open_page()
    data = trajectory_csv()
    swapped = {**TRAJECTORY_LANDMARKS, "base": TRAJECTORY_LANDMARKS["c7"], "c7": TRAJECTORY_LANDMARKS["base"]}
    add_files(page, upload("swapped.csv", data))
    c = card(page, "swapped.csv")
    for key, point in swapped.items():
        c.get_by_label(LABELS[key]).select_option(point)
    c.get_by_role("radio", name="right").check()
    compute(page)
    screenshot(page, "swapped_landmarks")

    expected = api_result(server, "swapped.csv", data, {"landmarks": swapped, "facing": "right"})
    warnings = page.locator(".notes-list li.warning")
    assert warnings.filter(has_text="the trunk points downward").count() == 1
    assert notes_shown(page) == expected["notes"]
    # the figure shows it too: C7 below the base, and the page says the neck is longer than the trunk
    assert_figure_at(page, expected, 0)
    fig = page.evaluate(FIGURE_JS)
    assert fig["joints"][1]["y"] < fig["joints"][0]["y"]
    checks = page.locator(".figure-checks").inner_text()
    assert "the neck (59 file units) is longer than the trunk (50 file units)" in checks


@pytest.mark.browser
def test_a_one_angle_export_is_flagged_before_compute_and_columns_cannot_repeat(open_page) -> None:
    page = open_page()
    one = ("Time (ms),Angle 1\n" + "".join(f"{i * 33},{10 + i * 0.1:.1f}\n" for i in range(60))).encode()
    add_files(page, upload("one_angle.csv", one), upload("angles.csv", angles_csv()))
    c = card(page, "one_angle.csv")
    assert "Three angles (θ1–θ3): no" in c.locator('[data-supplies="angles"]').inner_text()
    assert "three are needed" in c.locator('[data-supplies="angles"]').inner_text()
    assert "cannot supply three angles or four landmarks" in c.get_by_role("alert").inner_text()
    assert c.locator("select").count() == 0  # nothing to map, so no column can be picked three times

    # in a file with three columns, a column taken by one angle cannot be chosen for another
    a = card(page, "angles.csv")
    a.get_by_label("θ1 trunk").select_option("2")
    option = a.get_by_label("θ2 neck").locator('option[value="2"]')
    assert option.is_disabled() and "(used for θ1)" in option.inner_text()
    a.get_by_label("θ1 trunk").select_option("3")
    assert not option.is_disabled() and a.get_by_label("θ3 head").locator('option[value="3"]').is_disabled()

    # computing skips the one-angle file, and says so
    a.get_by_label("θ1 trunk").select_option("2")
    a.get_by_label("θ2 neck").select_option("3")
    a.get_by_label("θ3 head").select_option("4")
    a.get_by_label("Angle unit").select_option("deg")
    compute(page)
    assert "one_angle.csv: skipped" in page.locator(".status-list li.failed").inner_text()


@pytest.mark.browser
def test_the_figure_follows_the_keyboard_and_the_plots_on_100000_frames(open_page, server) -> None:
    """A long recording: the slider is keyboard-operable (End, arrows, Page keys), the figure is
    right at any frame, and hovering a plot drawn from bucket extremes still picks the real frame."""
    page = open_page()
    frames = 100_000
    data = angles_csv(frames=frames)
    add_files(page, upload("long.csv", data))
    c = card(page, "long.csv")
    for i, label in enumerate(("θ1 trunk", "θ2 neck", "θ3 head")):
        c.get_by_label(label).select_option(str(i + 2))
    c.get_by_label("Angle unit").select_option("deg")
    page.get_by_role("button", name="Compute forces").click()
    page.wait_for_selector('.plot[data-plot="base-force"] .main-svg', timeout=60_000)
    expected = api_result(server, "long.csv", data, {"columns": {"theta1": 2, "theta2": 3, "theta3": 4},
                                                     "angle_unit": "deg", "convention": "absolute",
                                                     "include_mass_matrix": False})
    assert len(expected["time"]) == frames

    slider = page.locator(".frame-slider")
    slider.focus()
    page.keyboard.press("End")
    page.wait_for_function(f"() => document.querySelector('.figure-svg').dataset.frame === '{frames - 1}'")
    assert_figure_at(page, expected, frames - 1)
    page.keyboard.press("ArrowLeft")
    page.wait_for_function(f"() => document.querySelector('.figure-svg').dataset.frame === '{frames - 2}'")
    assert_figure_at(page, expected, frames - 2)
    wait_for_cursor(page, expected["time"][frames - 2])
    assert slider.get_attribute("aria-valuetext").startswith(f"frame {frames - 2}, t = ")

    # mid-recording, several drawn points share each pixel: the frame is the one of the point plotly
    # hovers, a real frame of the recording within a pixel of the pointer
    drawn = set(plots(page)["forces"]["traces"][0]["x"])
    t = expected["time"][frames // 2]
    hover_plot_at(page, "forces", t)
    page.wait_for_function(f"() => document.querySelector('.figure-svg').dataset.frame !== '{frames - 2}'")
    i = page.evaluate(FIGURE_JS)["frame"]
    pixel = page.evaluate("() => { const ax = document.querySelector('.plot[data-plot=forces]')._fullLayout.xaxis; "
                          "return (ax.range[1] - ax.range[0]) / ax._length; }")
    assert expected["time"][i] in drawn and abs(expected["time"][i] - t) <= 2 * pixel
    assert_figure_at(page, expected, i)


@pytest.mark.browser
def test_a_forward_along_the_vertical_is_refused_with_where_it_points(open_page) -> None:
    """Forward along up is stopped in the page; one 2° off it is the service's problem, shown with
    the file and the setting it points at."""
    page = open_page()
    add_files(page, upload("walk.c3d", mocap.c3d_bytes()))
    c = card(page, "walk.c3d")
    forward = c.get_by_label("Forward (the way the subject faces)", exact=True)
    forward.select_option("+z")  # the C3D's up
    page.get_by_role("button", name="Compute forces").click()
    alert = page.locator("#run-status").get_by_role("alert")
    assert "walk.c3d: forward is along the vertical" in alert.inner_text()
    assert forward.get_attribute("aria-invalid") == "true"

    forward.select_option("vector")
    c.get_by_label("Forward as three numbers").fill("0,03; 0; 1")  # decimal commas, about 1.7° from up
    page.get_by_role("button", name="Compute forces").click()
    failed = page.locator(".status-list li.failed")
    failed.wait_for()
    text = failed.inner_text()
    assert "walk.c3d, setting forward, field options: forward (0.02999, 0, 0.9996) is 1.7° from the vertical" in text
    assert "Expected: a direction more than 5° from up" in text


@pytest.mark.browser
def test_a_markerless_c3d_maps_its_segments_as_suggested_and_computes(open_page, server) -> None:
    """Issue 18, item 9: a Theia3D export (segment poses, no points) gets a card with the segments mapping
    /v1/inspect suggests, and computes what the API computes."""
    page = open_page()
    data = mocap.theia_c3d_bytes()
    add_files(page, upload("theia.c3d", data))
    c = card(page, "theia.c3d")
    assert "segment poses (markerless)" in c.locator(".figures").inner_text()
    assert "Segment poses (θ1–θ3 and the base): yes" in c.locator('[data-supplies="segments"]').inner_text()
    chosen = {key: c.get_by_label(f"{label} segment").input_value()
              for key, label in (("theta1", "θ1 trunk"), ("theta2", "θ2 neck"), ("theta3", "θ3 head"),
                                 ("base", "Base of the trunk"))}
    segments = {"theta1": "torso_4X4", "theta2": "neck_4X4", "theta3": "head_4X4", "base": "pelvis_4X4"}
    assert chosen == segments
    compute(page)
    expected = api_result(server, "theia.c3d", data, {"segments": segments})
    drawn = plots(page)
    assert [t["y"] for t in drawn["forces"]["traces"][:3]] == [expected["F1"], expected["F2"], expected["F3"]]
    assert expected["input"]["source"]["kind"] == "segments"
    assert notes_shown(page) == expected["notes"]


@pytest.mark.browser
@pytest.mark.parametrize("width", [1280, 390])
def test_no_menu_of_a_file_card_is_cut_off(open_page, width) -> None:
    """Issue 18, item 10: the length-unit menu (and every other single-choice menu of the cards: the base's
    motion, forward) shows its whole chosen text, on a laptop and on a phone."""
    page = open_page(width, 900)
    add_files(page, upload("trial_points.csv", trajectory_csv()), upload("walk.c3d", mocap.c3d_bytes()),
              upload("theia.c3d", mocap.theia_c3d_bytes()))
    assert card(page, "trial_points.csv").get_by_label("Length unit of the points").count() == 1
    cut = page.evaluate("""() => [...document.querySelectorAll('.file-card select')].filter(s => !s.multiple)
        .map(s => { const c = document.createElement('canvas').getContext('2d'); const cs = getComputedStyle(s);
                    c.font = cs.font; const text = s.options[s.selectedIndex].text;
                    // the text, the padding and the arrow (about 18 px) within the control
                    return [s.labels[0] ? s.labels[0].innerText : s.getAttribute('aria-label'), text,
                            c.measureText(text).width + parseFloat(cs.paddingLeft) + parseFloat(cs.paddingRight) + 18,
                            s.clientWidth]; })
        .filter(([, , need, have]) => need > have)""")
    assert not cut, cut


@pytest.mark.browser
def test_a_mapping_left_incomplete_or_repeated_is_stopped_in_the_page_with_what_to_choose(open_page) -> None:
    """Each mapping's read(): an empty role is flagged and named (angle columns, markers); one marker set chosen
    for two landmarks is said with both."""
    page = open_page()
    add_files(page, upload("angles.csv", angles_csv()), upload("walk.c3d", mocap.c3d_bytes()))
    a = card(page, "angles.csv")
    a.get_by_label("θ1 trunk").select_option("2")
    a.get_by_label("θ3 head").select_option("4")
    a.get_by_label("Angle unit").select_option("deg")
    w = card(page, "walk.c3d")
    c7 = w.get_by_label("C7 (seventh cervical vertebra): one marker, or several for their mean")
    head = w.get_by_label("Head–neck joint (tragus or C1): one marker, or several for their mean")
    c7.select_option([])
    page.get_by_role("button", name="Compute forces").click()
    alert = page.locator("#run-status").get_by_role("alert")
    text = alert.inner_text()
    assert "angles.csv: choose the column for θ2 neck" in text, text
    assert "walk.c3d: choose one or more markers for C7" in text, text
    assert a.get_by_label("θ2 neck").get_attribute("aria-invalid") == "true"
    assert a.get_by_label("θ1 trunk").get_attribute("aria-invalid") != "true"
    assert c7.get_attribute("aria-invalid") == "true"

    a.get_by_label("θ2 neck").select_option("3")
    c7.select_option(head.evaluate("s => [...s.selectedOptions].map((o) => o.value)"))
    page.get_by_role("button", name="Compute forces").click()
    text = page.locator("#run-status").get_by_role("alert").inner_text()
    assert "walk.c3d: Head–neck joint uses the same markers as C7" in text, text
    assert "angles.csv" not in text, text
    assert head.get_attribute("aria-invalid") == "true"
