"""The dashboard's Analysis tab for a running study, in Chromium.

Six participants complete the quick pilot through the participant API and a
seventh is still at the instructions: the tab calls the look an interim one,
shows the tests, follows the researcher's choices (correction, who is
included), and its downloads hold the same numbers as the API.
"""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import httpx
import pytest
from e2e_env import ADMIN_TOKEN, Server, screenshot
from e2e_helpers import wait_step
from factories import Participant
from playwright.sync_api import Page, expect

pytestmark = pytest.mark.e2e


def test_the_analysis_tab_of_a_running_study(
    page: Page, server: Server, make_study, tmp_path: Path
) -> None:  # type: ignore[no-untyped-def]
    study = make_study("quick-pilot", n=7, name="Analysis tab study")
    with httpx.Client(base_url=server.url, timeout=60) as client:
        for p in study.participants[:6]:
            person = Participant(client=client, token=p["token"])
            person.session()
            person.complete(extras=False)
        unfinished = Participant(client=client, token=study.participants[6]["token"])
        unfinished.session()
        unfinished.consent()

    page.goto(f"{server.url}/admin")
    wait_step(page, "admin-login")
    page.get_by_test_id("admin-token").fill(ADMIN_TOKEN)
    page.get_by_test_id("admin-login").click()
    wait_step(page, "admin-studies")
    page.goto(f"{server.url}/admin/studies/{study.id}")
    wait_step(page, "admin-study")
    page.get_by_test_id("tab-analysis").click()
    wait_step(page, "admin-analysis")
    assert page.url.endswith(f"/admin/studies/{study.id}/analysis")

    expect(page.get_by_test_id("interim-warning")).to_contain_text("Interim look")
    expect(page.get_by_test_id("analysis-n")).to_contain_text("6 analysed")
    expect(page.get_by_test_id("analysis-n")).to_contain_text("incomplete: 1")
    row = page.locator(
        '[data-testid="comparisons-table"] tr[data-measure="BA"][data-block="pooled"]'
    )
    expect(row).to_have_attribute("data-pair", "cmaes-ig|cmaes")
    expect(row.locator("td").nth(4)).to_have_text("6")
    expect(page.get_by_test_id("scales-table")).to_contain_text("ba2")
    expect(page.get_by_test_id("analysis-plot-scales").locator("rect")).not_to_have_count(0)
    expect(page.get_by_test_id("comparisons-table")).to_contain_text("p (holm)")
    screenshot(page, "admin-analysis")

    # The researcher's choices reach the server and come back in the document.
    page.get_by_test_id("correction").select_option("none")
    expect(page.get_by_test_id("comparisons-table")).to_contain_text("p (none)")
    page.get_by_test_id("include-incomplete").check()
    expect(page.get_by_test_id("analysis-n")).to_contain_text("no answers yet: 1")

    # Both downloads hold the numbers the API serves for the same choices.
    with httpx.Client(
        base_url=server.url, headers={"Authorization": f"Bearer {ADMIN_TOKEN}"}, timeout=60
    ) as admin:
        api = admin.get(
            f"/api/v1/studies/{study.id}/analysis",
            params={"correction": "none", "include_incomplete": "true"},
        ).json()
    with page.expect_download() as download_info:
        page.get_by_test_id("analysis-json").click()
    saved = tmp_path / "analysis.json"
    download_info.value.save_as(saved)
    shown = json.loads(saved.read_text())
    assert shown["comparisons"] == api["comparisons"]
    assert shown["settings"]["correction"] == "none"

    with page.expect_download() as download_info:
        page.get_by_test_id("analysis-zip").click()
    zipped = tmp_path / "analysis.zip"
    download_info.value.save_as(zipped)
    with zipfile.ZipFile(io.BytesIO(zipped.read_bytes())) as z:
        names = z.namelist()
        doc = json.loads(z.read(next(n for n in names if n.endswith("/analysis.json"))))
        assert any(n.endswith("/report.html") for n in names)
    assert doc["comparisons"] == api["comparisons"]

    # Back to the overview through the other tab.
    page.get_by_test_id("tab-study").click()
    wait_step(page, "admin-study")
