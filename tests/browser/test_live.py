"""The page's live view: a computed file replayed through /v1/stream, its forces plotted as they arrive."""

from __future__ import annotations

import re

import numpy as np
import pytest

from tests.browser.test_page import add_files, angles_csv, compute, map_angle_columns, upload

LIVE_JS = """() => { const d = document.querySelector('.live-plot'); return {
    names: d.data.map(t => t.name), x: d.data.map(t => Array.from(t.x)), y: d.data.map(t => Array.from(t.y))}; }"""


@pytest.mark.browser
def test_the_live_view_replays_the_file_through_the_stream_and_shows_the_lag(open_page, screenshot) -> None:
    frames = 360  # 6 s at 60 Hz
    page = open_page()
    add_files(page, upload("angles.csv", angles_csv(frames=frames)))
    map_angle_columns(page, "angles.csv")
    compute(page)
    live = page.locator("section.live")
    live.get_by_label("Lag").select_option("0.1")
    live.get_by_label("Speed").select_option("4")
    live.get_by_role("button", name="Stream it live").click()
    # answers arrive while frames are still being sent, and the status names the lag and the round trip
    page.wait_for_function("() => /Sent \\d+ of 360 frames, [1-9]\\d* answered/.test("
                           "document.querySelector('section.live .status').textContent)", timeout=30_000)
    status = live.locator(".status")
    status.filter(has_text="Done: 360 of 360 frames answered").wait_for(timeout=60_000)
    assert "lag (0.1 s) plus" in status.inner_text() and "ms of round trip" in status.inner_text()
    assert live.get_by_role("button", name="Stream it live").is_enabled()
    screenshot(page, "live_view")
    plot = page.evaluate(LIVE_JS)
    assert plot["names"][:3] == ["F1 (trunk), live", "F2 (neck), live", "F3 (head), live"]
    t_live, t_off = np.array(plot["x"][0]), np.array(plot["x"][3])
    assert t_live.shape[0] == frames and np.allclose(np.sort(t_live), t_off)
    for j in range(3):  # the streamed forces beside the offline answer: close after the warm-up
        live_f = np.array(plot["y"][j])[np.argsort(t_live)]
        off_f = np.array(plot["y"][3 + j])
        inner = slice(150, frames - 60)
        peak = np.abs(off_f[inner]).max()
        assert np.sqrt(np.mean((live_f[inner] - off_f[inner]) ** 2)) < 0.1 * peak


@pytest.mark.browser
def test_the_docs_browser_example_runs_on_the_page(open_page) -> None:
    """docs/streaming.md's JavaScript example, run as written in the service's own page."""
    from tests.service.test_stream_docs import example

    page = open_page()
    logs: list[str] = []
    page.on("console", lambda m: logs.append(m.text))
    page.evaluate(f"() => {{ {example('js')} }}")
    page.wait_for_function("() => true")
    deadline = 60_000
    page.wait_for_timeout(1000)
    waited = 1000
    while not any(text.startswith("answered") for text in logs) and waited < deadline:
        page.wait_for_timeout(500)
        waited += 500
    assert "answered 1000 of 1000 frames" in logs, logs[-5:]
    assert "closed 1000 stopped" in logs
    rows = [text for text in logs if re.fullmatch(r"\d+\.\d\d( -?\d+\.\d\d){3}", text)]
    assert len(rows) == 1000


@pytest.mark.browser
def test_the_live_view_sends_only_the_processing_a_stream_honours(open_page) -> None:
    """The list of processing fields a stream honours comes from the API's schema (StreamStart's
    x-honoured-processing, the core's HONOURED_PROCESSING), not from a copy in the page."""
    from hns_core.streaming import HONOURED_PROCESSING

    page = open_page()
    sent = page.evaluate("""async () => {
        const { startMessage } = await import('/static/js/live.js');
        const { schemas } = await import('/static/js/api.js');
        const keys = (await schemas()).StreamStart['x-honoured-processing'];
        const result = { processing: { time: { sample_rate_hz: 60 } }, model: 'nonlinear', kinematics: {} };
        const options = { processing: { whittaker_order: 3, max_gap_s: 0.2, filter: 'butterworth', cutoff_hz: 6 } };
        return { keys, message: startMessage(result, options, 0.1, keys) };
    }""")
    assert sent["keys"] == list(HONOURED_PROCESSING)
    assert sent["message"]["processing"] == {"whittaker_order": 3, "max_gap_s": 0.2}
