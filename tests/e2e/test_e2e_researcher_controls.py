"""A researcher's own study from the dashboard: protocol mistakes shown by line, Validate before
Create, a second study of one name, a preview, an exclusion, a withdrawal, closing and archiving.

The participants whose data the researcher then controls go through quick-pilot over HTTP (the
participant's browser path is tested elsewhere); everything the researcher does goes through the
dashboard in Chromium, and its effects are checked in the exports and the balance counts.
"""

from __future__ import annotations

import csv
import io
import re
import uuid
import zipfile
from typing import Any

import pytest
from e2e_env import ADMIN_TOKEN, REPO, Server, screenshot
from e2e_helpers import wait_step
from playwright.sync_api import BrowserContext, Page, expect

pytestmark = pytest.mark.e2e

QUICK_PILOT = (REPO / "study_protocols" / "quick-pilot.yaml").read_text()


def _login(page: Page, server: Server) -> None:
    page.goto(f"{server.url}/admin")
    wait_step(page, "admin-login")
    page.get_by_test_id("admin-token").fill(ADMIN_TOKEN)
    page.get_by_test_id("admin-login").click()
    wait_step(page, "admin-studies")


def _complete_by_http(server: Server, token: str) -> None:
    """quick-pilot start to finish over the participant API (two rankings per trial)."""
    with server.participant(token) as p:

        def post(path: str, body: dict[str, Any] | None = None) -> dict[str, Any]:
            r = p.post(f"/api/v1/session/{path}", json=body or {})
            assert r.status_code == 200, r.text
            return dict(r.json())

        doc = post("consent", {"agree": True})
        doc = post("instructions/done")
        while doc["step"] != "done":
            if doc["step"] == "ranking":
                if doc["trial"]["can_finish"]:
                    doc = post("finish-trial")
                    continue
                ids = [c["id"] for c in doc["query"]["candidates"]]
                doc = post(
                    "rankings",
                    {"query_id": doc["query"]["id"], "ranking": ids,
                     "client_event_id": str(uuid.uuid4())},
                )  # fmt: skip
            elif doc["step"] == "questionnaire":
                q = doc["questionnaire"]
                doc = post("questionnaire", {"answers": {i["id"]: q["scale"]["min"] + 2
                                                         for i in q["items"]}})  # fmt: skip
            elif doc["step"] == "block_ranking":
                doc = post(
                    "block-ranking", {"ranking": [t["id"] for t in doc["block_ranking"]["trials"]]}
                )
            else:
                raise AssertionError(f"unexpected step {doc['step']}")


def _export(server: Server, study_id: int) -> dict[str, list[dict[str, str]]]:
    with server.admin() as admin:
        r = admin.get(f"/api/v1/studies/{study_id}/export.zip")
        assert r.status_code == 200
    with zipfile.ZipFile(io.BytesIO(r.content)) as z:
        return {
            name.rsplit("/", 1)[-1][:-4]: list(csv.DictReader(io.StringIO(z.read(name).decode())))
            for name in z.namelist()
            if name.endswith(".csv")
        }


def _balance(page: Page) -> dict[str, tuple[str, str]]:
    """Condition key -> (assigned, completed), as the dashboard's balance table shows them."""
    rows = page.get_by_test_id("balance-row")
    out = {}
    for i in range(rows.count()):
        row = rows.nth(i)
        out[row.get_attribute("data-condition-key") or ""] = (
            row.locator('[data-col="participants"]').inner_text(),
            row.locator('[data-col="completed"]').inner_text(),
        )
    return out


@pytest.mark.slow
def test_protocol_mistakes_by_line_validate_then_create_and_a_second_study_of_one_name(
    page: Page, server: Server
) -> None:
    _login(page, server)
    # The folder the server really reads, not a guess.
    expect(page.get_by_test_id("protocols-dir")).to_have_text(str(REPO / "study_protocols"))

    typo = QUICK_PILOT.replace("algorithms: [cmaes-ig, cmaes]", "algorithms: [cmaes-ig, cmaez]")
    typo = typo.replace("  k: 3", "  k: 30")
    line_of = {  # 1-based lines of the two mistakes in the pasted text
        what: typo.splitlines().index(text) + 1
        for what, text in (("k", "  k: 30"), ("algorithm", "    algorithms: [cmaes-ig, cmaez]"))
    }
    page.get_by_test_id("protocol-source-yaml").check()
    page.get_by_test_id("protocol-yaml").fill(typo)
    page.get_by_test_id("validate-protocol").click()
    result = page.get_by_test_id("validation-result")
    expect(result).to_have_attribute("data-ok", "false")
    problems = page.get_by_test_id("validation-problems").locator("li")
    # One problem per line, in file order, each with the line the API gave.
    expect(problems).to_have_count(2)
    assert [problems.nth(i).get_attribute("data-line") for i in range(2)] == [
        str(line_of["k"]), str(line_of["algorithm"])]  # fmt: skip
    expect(problems.nth(0)).to_contain_text(f"line {line_of['k']}")
    expect(problems.nth(1)).to_contain_text(f"line {line_of['algorithm']}, column")
    expect(problems.nth(1)).to_contain_text("did you mean 'cmaes'?")
    screenshot(page, "admin-validate-problems")
    # Creating it fails the same way, and creates nothing.
    page.get_by_test_id("study-name").fill("Typo study")
    page.get_by_test_id("create-study").click()
    created = page.get_by_test_id("create-problems").locator("li")
    expect(created).to_have_count(2)
    expect(created.nth(1)).to_contain_text(f"line {line_of['algorithm']}")
    with server.admin() as admin:
        assert all(s["name"] != "Typo study" for s in admin.get("/api/v1/studies").json())

    # Fixed: Validate shows the design before anything is created.
    page.get_by_test_id("protocol-yaml").fill(QUICK_PILOT)
    page.get_by_test_id("validate-protocol").click()
    expect(result).to_have_attribute("data-ok", "true")
    design = page.get_by_test_id("design-summary")
    expect(design).to_contain_text("condition orders: 4")
    expect(design).to_contain_text("each algorithm paired with each variant equally often")
    screenshot(page, "admin-validate-design")

    name = f"Own study {uuid.uuid4().hex[:6]}"
    page.get_by_test_id("study-name").fill(name)
    page.get_by_test_id("create-study").click()
    wait_step(page, "admin-study")
    assert page.title() == f"{name} · PrefLab dashboard"

    # The same name again: the dashboard asks, and only "Create it anyway" makes a second one.
    page.get_by_role("link", name="Studies").first.click()
    wait_step(page, "admin-studies")
    page.get_by_label("A file in").check()
    page.get_by_test_id("protocol-file").select_option("quick-pilot.yaml")
    page.get_by_test_id("study-name").fill(name)
    page.get_by_test_id("create-study").click()
    expect(page.get_by_test_id("same-name-message")).to_contain_text(f"already called '{name}'")
    page.get_by_role("button", name="Choose another name").click()
    expect(page.get_by_test_id("same-name-message")).to_have_count(0)
    with server.admin() as admin:
        assert [s["name"] for s in admin.get("/api/v1/studies").json()].count(name) == 1
    page.get_by_test_id("create-study").click()
    page.get_by_test_id("create-same-name").click()
    wait_step(page, "admin-study")
    with server.admin() as admin:
        assert [s["name"] for s in admin.get("/api/v1/studies").json()].count(name) == 2


@pytest.mark.slow
def test_preview_exclude_withdraw_close_and_archive_from_the_dashboard(
    page: Page, context: BrowserContext, server: Server, make_study
) -> None:
    # quick-pilot on a 1-7 scale, so that a plot starting at 0 would show.
    one_to_seven = QUICK_PILOT.replace(
        "    min: 0\n    max: 8\n    labels: {0: Strongly disagree, 8: Strongly agree}",
        "    min: 1\n    max: 7\n    labels: {1: Strongly disagree, 7: Strongly agree}",
    )
    assert one_to_seven != QUICK_PILOT
    study = make_study(one_to_seven, n=3)
    kept, excluded, withdrawn = study.participants
    for p in (kept, excluded, withdrawn):
        _complete_by_http(server, p["token"])
    _login(page, server)
    page.goto(f"{server.url}/admin/studies/{study.id}")
    wait_step(page, "admin-study")
    rows = page.get_by_test_id("participant-row")
    expect(rows).to_have_count(3)
    balance_before = _balance(page)

    # Preview: a participant link in a new tab, flagged, never in the balance or the results.
    with context.expect_page() as opened:
        page.get_by_test_id("preview-study").click()
    preview_page = opened.value
    wait_step(preview_page, "consent")
    preview_page.get_by_test_id("consent-agree").click()
    wait_step(preview_page, "instructions")
    preview_page.close()
    expect(rows).to_have_count(4)
    page.get_by_test_id("filter-preview").check()
    expect(rows).to_have_count(1)
    expect(rows.first.get_by_test_id("participant-kind")).to_have_text("preview")
    page.get_by_test_id("filter-all").check()
    assert _balance(page) == balance_before
    summary = page.get_by_test_id("summary-counts")
    expect(summary).to_contain_text("3 participants, 3 completed")
    # The questionnaire's plot starts at the scale's minimum and is labelled there.
    ticks = page.get_by_test_id("plot-questionnaire").locator("text.tick:not(.value)")
    expect(ticks.first).to_have_text("1")
    assert "0" not in ticks.all_inner_texts()

    # Exclude, with the reason required.
    row = page.locator(f'[data-testid="participant-row"][data-label="{excluded["label"]}"]')
    row.get_by_test_id("exclude").click()
    row.get_by_test_id("exclude-confirm").click()
    expect(row.get_by_role("alert")).to_contain_text("Say why")
    row.get_by_test_id("exclude-reason").fill("answered every item the same")
    row.get_by_test_id("exclude-confirm").click()
    expect(row.get_by_test_id("participant-excluded")).to_contain_text(
        "answered every item the same"
    )
    page.get_by_test_id("filter-excluded").check()
    expect(rows).to_have_count(1)
    page.get_by_test_id("filter-all").check()
    # "Results so far": real participants by default, the excluded one left out (and said so).
    expect(page.get_by_test_id("summary-real")).to_be_checked()
    expect(summary).to_contain_text("2 participants, 2 completed (1 excluded from analysis")
    page.get_by_test_id("summary-include-excluded").check()
    expect(summary).to_contain_text("3 participants, 3 completed")
    rows_now = _export(server, study.id)
    (excluded_row,) = [r for r in rows_now["participants"] if r["label"] == excluded["label"]]
    assert excluded_row["excluded"] == "true"
    assert any(r["participant_id"] == str(excluded["id"]) for r in rows_now["rankings"])

    # Withdraw: asks for the label; then every row of theirs is gone and the balance changes.
    before = _export(server, study.id)
    assert any(str(withdrawn["id"]) == r.get("participant_id") for r in before["rankings"])
    row = page.locator(f'[data-testid="participant-row"][data-label="{withdrawn["label"]}"]')
    row.get_by_test_id("withdraw").click()
    confirm = row.get_by_test_id("withdraw-confirm")
    expect(confirm).to_be_disabled()
    row.get_by_test_id("withdraw-label").fill("not the label")
    expect(confirm).to_be_disabled()
    row.get_by_role("button", name="Keep the data").click()
    assert _export(server, study.id) == before  # nothing happened
    row.get_by_test_id("withdraw").click()
    row.get_by_test_id("withdraw-label").fill(withdrawn["label"])
    row.get_by_test_id("withdraw-reason").fill("asked by email")
    screenshot(page, "admin-withdraw")
    row.get_by_test_id("withdraw-confirm").click()
    expect(page.get_by_test_id("live-polite")).to_contain_text(
        re.compile(rf"{re.escape(withdrawn['label'])} withdrawn: \d+ rows deleted")
    )
    expect(rows).to_have_count(3)  # the other two and the preview
    expect(page.get_by_test_id("withdrawal")).to_contain_text(withdrawn["label"])
    after = _export(server, study.id)
    for table, table_rows in after.items():
        if table == "withdrawals":
            continue
        assert all(r.get("participant_id") != str(withdrawn["id"]) for r in table_rows), table
        assert all(r.get("label") != withdrawn["label"] for r in table_rows), table
    (record,) = after["withdrawals"]
    assert (record["participant_label"], record["reason"]) == (withdrawn["label"], "asked by email")
    key = withdrawn["condition_key"]
    assert int(balance_before[key][1]) >= 1
    expect(page.locator(f'[data-testid="balance-row"][data-condition-key="{key}"] '
                        '[data-col="completed"]')).to_have_text(
        str(int(balance_before[key][1]) - 1))  # fmt: skip

    # Close the public link: it takes nobody new.
    page.get_by_test_id("enrolment-closed").click()
    expect(page.get_by_test_id("enrolment-status")).to_have_attribute("data-accepting", "false")
    with server.admin() as admin:
        detail = admin.get(f"/api/v1/studies/{study.id}").json()
        assert detail["enrolment"]["status"] == "closed"
        r = admin.post(f"/api/v1/studies/{study.id}/enrol", json={"external_id": "new-person"})
        assert r.status_code == 409, r.text

    # Archive (asks first): read-only; adding participants is off; sessions cannot go on.
    page.get_by_test_id("archive-study").click()
    page.get_by_test_id("archive-confirm").click()
    expect(page.get_by_test_id("archived-banner")).to_be_visible()
    expect(page.get_by_test_id("add-participants")).to_be_disabled()
    expect(page.get_by_test_id("preview-study")).to_be_disabled()
    with server.admin() as admin:
        assert admin.get(f"/api/v1/studies/{study.id}").json()["archived_at"]
    screenshot(page, "admin-archived")
    page.get_by_test_id("unarchive-study").click()
    expect(page.get_by_test_id("archived-banner")).to_have_count(0)
