"""A researcher uses the dashboard: log in, create a study, add participants, watch, export.

Two participants then work through the study in the same browser (one all the
way, one partway); the dashboard's live progress, plots and timeline follow,
and the downloaded zip's rankings are exactly the rankings they made.
"""

from __future__ import annotations

import csv
import io
import re
import zipfile
from pathlib import Path

import pytest
from e2e_env import ADMIN_TOKEN, Server, screenshot
from e2e_helpers import (
    Record,
    answer_questionnaire_by_mouse,
    block_rank_by_mouse,
    consent_and_instructions_by_mouse,
    current_query,
    drag,
    finish_trial_by_mouse,
    rank_by_mouse,
    rankings_from_export,
    wait_step,
)
from playwright.sync_api import BrowserContext, Page, expect

pytestmark = pytest.mark.e2e

BAD_PROTOCOL = """\
name: broken-pilot
title: Broken pilot
consent:
  title: Consent
  text: Do you agree to take part?
instructions:
  title: Instructions
  text: Rank the candidates.
trials:
  min_iterations: 5
  max_iterations: 2
blocks:
  - name: b
    title: B
    domain: synthetic-d6
    algorithms: [cmaes-ig, cmaes-ig]
    variants: [one, two]
"""


def _login(page: Page, server: Server) -> None:
    page.goto(f"{server.url}/admin")
    wait_step(page, "admin-login")
    page.get_by_test_id("admin-token").fill("not-the-token")
    page.get_by_test_id("admin-login").click()
    expect(page.locator("#login-error")).to_contain_text("not accepted")
    page.get_by_test_id("admin-token").fill(ADMIN_TOKEN)
    page.get_by_test_id("admin-login").click()
    wait_step(page, "admin-studies")


def _complete_participant(page: Page, url: str) -> Record:
    """The whole quick-pilot by mouse, with a favorite and a predicted-best view."""
    record = Record()
    page.goto(url)
    consent_and_instructions_by_mouse(page)
    _, ids = current_query(page)
    page.locator(f'[data-testid="candidate"][data-candidate-id="{ids[0]}"]').click()
    drag(page, page.locator(f'[data-candidate-id="{ids[0]}"]'), page.get_by_test_id("favorite"))
    record.rankings.append(rank_by_mouse(page, current_query(page)[1]))
    page.get_by_test_id("predicted-best").click()
    expect(page.get_by_test_id("viewer")).to_have_attribute("data-kind", "predicted_best")
    record.rankings.append(rank_by_mouse(page, current_query(page)[1]))
    finish_trial_by_mouse(page)
    record.answers.append(answer_questionnaire_by_mouse(page, pick=1))
    for _ in range(3):
        record.rankings.append(rank_by_mouse(page, current_query(page)[1][::-1]))
    record.answers.append(answer_questionnaire_by_mouse(page, pick=5))
    record.block_rankings.append(block_rank_by_mouse(page))
    wait_step(page, "done")
    return record


@pytest.mark.slow
def test_researcher_creates_a_study_adds_participants_and_exports_what_they_did(
    page: Page, context: BrowserContext, server: Server, tmp_path: Path
) -> None:
    context.grant_permissions(["clipboard-read", "clipboard-write"])
    _login(page, server)
    screenshot(page, "admin-studies")

    # A protocol that does not validate: the errors name the fields, nothing is created.
    page.get_by_test_id("protocol-source-yaml").check()
    page.get_by_test_id("protocol-yaml").fill(BAD_PROTOCOL)
    page.get_by_test_id("study-name").fill("Broken")
    page.get_by_test_id("create-study").click()
    error = page.get_by_test_id("create-error")
    expect(error).to_contain_text("trials")
    expect(error).to_contain_text("blocks.0")
    with server.admin() as admin:
        assert all(s["name"] != "Broken" for s in admin.get("/api/v1/studies").json())

    # The real thing, from the protocol file.
    page.get_by_label("A file in").check()
    page.get_by_test_id("protocol-file").select_option("quick-pilot.yaml")
    page.get_by_test_id("study-name").fill("Dashboard pilot")
    page.get_by_test_id("create-study").click()
    wait_step(page, "admin-study")
    expect(page.get_by_role("heading", level=1)).to_have_text("Dashboard pilot")
    study_id = int(page.locator("main[data-study-id]").get_attribute("data-study-id") or "0")

    page.get_by_test_id("add-count").fill("2")
    page.get_by_test_id("add-participants").click()
    rows = page.get_by_test_id("participant-row")
    expect(rows).to_have_count(2)
    links = [rows.nth(i).get_by_test_id("participant-link").inner_text() for i in range(2)]
    assert all(re.fullmatch(rf"{re.escape(server.url)}/p/[\w-]+", link) for link in links)
    rows.nth(0).get_by_role("button", name=re.compile("Copy the link")).click()
    assert page.evaluate("() => navigator.clipboard.readText()") == links[0]
    rows.nth(0).get_by_role("button", name=re.compile("QR code")).click()
    expect(rows.nth(0).get_by_test_id("qr-code")).to_be_visible()
    # Each row shows its counterbalanced condition order.
    for i in range(2):
        expect(rows.nth(i)).to_contain_text("pilot: ")
    expect(rows.nth(0).get_by_test_id("participant-progress")).to_contain_text("consent")

    # Participant 1 does the whole study; participant 2 stops after one ranking.
    worker = context.new_page()
    first = _complete_participant(worker, links[0])
    worker.goto(links[1])
    consent_and_instructions_by_mouse(worker)
    second = Record(rankings=[rank_by_mouse(worker, current_query(worker)[1])])
    worker.close()

    # Live progress (the dashboard polls; no reload).
    progress = [rows.nth(i).get_by_test_id("participant-progress") for i in range(2)]
    expect(progress[0]).to_contain_text("done", timeout=15_000)
    expect(progress[1]).to_contain_text("trial 1 · query 2 — ranking", timeout=15_000)
    reward_plot = page.get_by_test_id("plot-reward")
    expect(reward_plot.locator("polyline")).to_have_count(2, timeout=15_000)
    expect(page.get_by_test_id("plot-questionnaire").locator("rect")).not_to_have_count(0)
    expect(page.get_by_test_id("plot-block-rank").locator("rect")).not_to_have_count(0)
    expect(page.get_by_test_id("summary-counts")).to_contain_text("2 participants, 1 completed")
    expect(page.get_by_test_id("domain")).to_contain_text("synthetic-d6 (synthetic)")
    screenshot(page, "admin-study")

    # The zip holds exactly what the two participants did.
    with page.expect_download() as download_info:
        page.get_by_test_id("export-zip").click()
    zip_path = tmp_path / "export.zip"
    download_info.value.save_as(zip_path)
    with zipfile.ZipFile(zip_path) as z:
        names = z.namelist()

        def member(name: str) -> str:
            return next(n for n in names if n.rsplit("/", 1)[-1] == name)

        rankings = list(csv.DictReader(io.StringIO(z.read(member("rankings.csv")).decode())))
        assert member("data_dictionary.md")
        assert any(n.endswith(".yaml") for n in names)
    done = {s.query_id: s.ranking for s in first.rankings + second.rankings}
    assert rankings_from_export(rankings) == done

    # One table on its own.
    with page.expect_download() as download_info:
        page.get_by_test_id("export-block_rankings").click()
    block_csv = tmp_path / "block_rankings.csv"
    download_info.value.save_as(block_csv)
    block_rows = list(csv.DictReader(io.StringIO(block_csv.read_text("utf-8"))))
    ordered = sorted(block_rows, key=lambda r: int(r["rank"]))
    assert [r["trial_id"] for r in ordered] == first.block_rankings[0]

    # The first participant's timeline: rankings, plays, the favorite, the predicted best.
    rows.nth(0).get_by_role("link", name="Timeline").click()
    wait_step(page, "admin-timeline")
    table = page.get_by_test_id("timeline-table")
    expect(table.locator('tr[data-kind="ranking"]')).to_have_count(5)
    expect(table.locator('tr[data-kind="favorite"]')).to_have_count(1)
    expect(table.locator('tr[data-kind="predicted_best"]')).to_have_count(1)
    expect(table.locator('tr[data-kind="play"]')).not_to_have_count(0)
    screenshot(page, "admin-timeline")
    assert study_id > 0
