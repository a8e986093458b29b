"""A participant completes quick-pilot in a real Chromium against the real server.

quick-pilot: one block, two trials (min 2 / max 3 rankings), k = 3, a
two-item questionnaire, an end-of-block ranking. The first participant uses
the mouse (drag and drop), the second the keyboard only; the export must hold
exactly what each of them did.
"""

from __future__ import annotations

import pytest
from e2e_env import Server, screenshot
from e2e_helpers import (
    Record,
    answer_questionnaire_by_keyboard,
    answer_questionnaire_by_mouse,
    block_rank_by_keyboard,
    block_rank_by_mouse,
    csv_rows,
    current_query,
    drag,
    expect_slots,
    finish_trial_by_keyboard,
    finish_trial_by_mouse,
    press_button_by_keyboard,
    rank_by_keyboard,
    rank_by_mouse,
    rankings_from_export,
    tab_to,
    wait_step,
)
from playwright.sync_api import Page, expect

pytestmark = pytest.mark.e2e


def _lowest_first(candidate_ids: list[str], shift: int) -> list[str]:
    """A different arrangement per query, so a mix-up of slots would show in the export."""
    s = shift % len(candidate_ids)
    return candidate_ids[s:] + candidate_ids[:s]


def _check_export(server: Server, study_id: int, participant_id: int, record: Record) -> None:
    with server.admin() as admin:
        rows = csv_rows(admin.get(f"/api/v1/studies/{study_id}/export/rankings.csv").text)
        mine = [r for r in rows if int(r["participant_id"]) == participant_id]
        assert rankings_from_export(mine) == {s.query_id: s.ranking for s in record.rankings}
        for row in mine:
            submitted = next(s for s in record.rankings if s.query_id == row["query_id"])
            assert int(row["trajectory_id"]) == submitted.trajectory_ids[row["candidate_id"]]
        # each ranking applied exactly once
        assert len(mine) == 3 * len(record.rankings)

        answers = csv_rows(admin.get(f"/api/v1/studies/{study_id}/export/questionnaire.csv").text)
        got = [
            {r["item_id"]: int(r["value"]) for r in answers if r["trial_id"] == trial_id}
            for trial_id in dict.fromkeys(
                r["trial_id"] for r in answers if int(r["participant_id"]) == participant_id
            )
        ]
        assert got == record.answers

        blocks = csv_rows(admin.get(f"/api/v1/studies/{study_id}/export/block_rankings.csv").text)
        mine_blocks = sorted(
            (r for r in blocks if int(r["participant_id"]) == participant_id),
            key=lambda r: int(r["rank"]),
        )
        assert [r["trial_id"] for r in mine_blocks] == record.block_rankings[0]


@pytest.mark.slow
def test_participant_completes_quick_pilot_by_mouse(page: Page, server: Server, make_study) -> None:
    study = make_study("quick-pilot", n=1)
    participant = study.participants[0]
    record = Record()
    page.goto(participant["url"])

    wait_step(page, "consent")
    screenshot(page, "consent")
    page.get_by_test_id("consent-agree").click()
    wait_step(page, "instructions")
    screenshot(page, "instructions")
    page.get_by_test_id("instructions-done").click()
    wait_step(page, "ranking")

    # Trial 1: play every candidate, favorite one, rank, view the predicted best, rank, finish.
    for n in range(2):
        _, ids = current_query(page)
        for cid in ids:
            page.locator(f'[data-testid="candidate"][data-candidate-id="{cid}"]').click()
            expect(page.get_by_test_id("viewer")).to_have_attribute("data-kind", "candidate")
        if n == 0:
            drag(
                page,
                page.locator('[data-testid="candidate"]').first,
                page.get_by_test_id("favorite"),
            )
            expect(page.get_by_test_id("favorite-item")).to_be_visible()
            # No prediction before the first ranking: the button waits, and says why.
            expect(page.get_by_test_id("predicted-best")).to_be_disabled()
            slots = page.locator('[data-testid="rank-slot"]')
            drag(page, page.locator(f'[data-candidate-id="{ids[0]}"]'), slots.nth(0))
            drag(page, page.locator(f'[data-candidate-id="{ids[1]}"]'), slots.nth(1))
            expect_slots(page, [ids[0], ids[1], None])
            expect(page.get_by_test_id("submit")).to_be_disabled()
            screenshot(page, "ranking")
        else:
            page.get_by_test_id("predicted-best").click()
            expect(page.get_by_test_id("viewer")).to_have_attribute("data-kind", "predicted_best")
        expect(page.get_by_test_id("finish-trial")).to_be_disabled()
        record.rankings.append(rank_by_mouse(page, _lowest_first(ids, n)))
    expect(page.get_by_test_id("finish-trial")).to_be_enabled()
    # Finishing asks first; going back keeps the trial going.
    page.get_by_test_id("finish-trial").click()
    page.get_by_role("button", name="Keep ranking").click()
    expect(page.get_by_test_id("submit")).to_be_visible()
    finish_trial_by_mouse(page)
    record.answers.append(answer_questionnaire_by_mouse(page, pick=2))
    screenshot_after = page.locator("main[data-step]").get_attribute("data-step")
    assert screenshot_after == "ranking"

    # Trial 2 runs to max_iterations (3) and then ends by itself.
    for n in range(3):
        _, ids = current_query(page)
        record.rankings.append(rank_by_mouse(page, _lowest_first(ids, n + 1)))
    wait_step(page, "questionnaire")
    screenshot(page, "questionnaire")
    record.answers.append(answer_questionnaire_by_mouse(page, pick=6))

    wait_step(page, "block_ranking")
    screenshot(page, "block-ranking")
    record.block_rankings.append(block_rank_by_mouse(page, reverse=True))
    wait_step(page, "done")
    expect(page.get_by_test_id("completion-code")).to_have_text("PILOT-OK")
    screenshot(page, "done")

    _check_export(server, study.id, participant["id"], record)


@pytest.mark.slow
def test_participant_completes_quick_pilot_by_keyboard_only(
    page: Page, server: Server, make_study
) -> None:
    study = make_study("quick-pilot", n=1)
    participant = study.participants[0]
    record = Record()
    page.goto(participant["url"])

    wait_step(page, "consent")
    press_button_by_keyboard(page, "consent-agree")
    wait_step(page, "instructions")
    press_button_by_keyboard(page, "instructions-done")
    wait_step(page, "ranking")

    for n in range(2):
        _, ids = current_query(page)
        if n == 0:
            # F on a focused box makes it the favorite; the live region says so.
            tab_to(page, f'[data-box-main="{ids[1]}"]')
            page.keyboard.press("f")
            expect(page.get_by_test_id("favorite-item")).to_be_visible()
            expect(page.get_by_test_id("live-polite")).to_contain_text("is now your favorite")
            expect(page.get_by_test_id("predicted-best")).to_be_disabled()
        else:
            press_button_by_keyboard(page, "predicted-best")
            expect(page.get_by_test_id("viewer")).to_have_attribute("data-kind", "predicted_best")
        record.rankings.append(rank_by_keyboard(page, _lowest_first(ids, n)))
        expect(page.get_by_test_id("live-polite")).to_contain_text("Ranking received")
    finish_trial_by_keyboard(page)
    record.answers.append(answer_questionnaire_by_keyboard(page, pick=4))

    for n in range(3):
        wait_step(page, "ranking")
        _, ids = current_query(page)
        record.rankings.append(rank_by_keyboard(page, _lowest_first(ids, 2 * n)))
    record.answers.append(answer_questionnaire_by_keyboard(page, pick=7))
    record.block_rankings.append(block_rank_by_keyboard(page))
    wait_step(page, "done")
    expect(page.get_by_test_id("completion-code")).to_have_text("PILOT-OK")

    _check_export(server, study.id, participant["id"], record)
