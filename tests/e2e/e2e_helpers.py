"""Drive the participant app the way a person does: by mouse drag-and-drop, or by keyboard only.

Every action goes through the page (no API shortcuts for what the participant
does); the API is read only to learn what the server expects (e.g. the pending
query) and to check what it stored.
"""

from __future__ import annotations

import csv
import io
import re
from dataclasses import dataclass, field
from typing import Any

from playwright.sync_api import Locator, Page, expect

STEP_TIMEOUT_MS = 30_000


@dataclass
class Submitted:
    """One ranking the participant submitted, as they made it."""

    query_id: str
    ranking: list[str]  # candidate ids, most preferred first
    trajectory_ids: dict[str, int]  # candidate id -> trajectory id


@dataclass
class Record:
    rankings: list[Submitted] = field(default_factory=list)
    block_rankings: list[list[str]] = field(default_factory=list)
    answers: list[dict[str, int]] = field(default_factory=list)


def step_of(page: Page) -> str:
    return page.locator("main[data-step]").first.get_attribute("data-step") or ""


def wait_step(page: Page, step: str) -> None:
    expect(page.locator(f'main[data-step="{step}"]')).to_be_visible(timeout=STEP_TIMEOUT_MS)


def wait_new_query(page: Page, old_query_id: str) -> None:
    """After a submit: either a different query is shown or the trial has moved on."""
    page.wait_for_function(
        """old => {
            const main = document.querySelector('main[data-step]');
            if (!main) return false;
            if (main.dataset.step !== 'ranking') return true;
            return main.dataset.queryId && main.dataset.queryId !== old;
        }""",
        arg=old_query_id,
        timeout=STEP_TIMEOUT_MS,
    )


def drag(page: Page, source: Locator, target: Locator, *, steps: int = 12) -> None:
    """A human-like drag: press, move in small steps, release over the target's centre."""
    source.scroll_into_view_if_needed()
    box = source.bounding_box()
    assert box is not None
    # Grab the box by its label area (its top part), not by a button.
    x0, y0 = box["x"] + box["width"] / 2, box["y"] + 18
    page.mouse.move(x0, y0)
    page.mouse.down()
    page.mouse.move(x0 + 8, y0 + 8, steps=2)
    target.scroll_into_view_if_needed()
    tbox = target.bounding_box()
    assert tbox is not None
    page.mouse.move(tbox["x"] + tbox["width"] / 2, tbox["y"] + tbox["height"] / 2, steps=steps)
    page.mouse.up()


def current_query(page: Page) -> tuple[str, list[str]]:
    main = page.locator('main[data-step="ranking"]')
    expect(main).to_have_attribute("data-query-id", re.compile(r".+"))
    query_id = main.get_attribute("data-query-id") or ""
    ids = page.locator('[data-testid="candidate"]').evaluate_all(
        "els => els.map(e => e.dataset.candidateId)"
    )
    return query_id, sorted(ids)


def slot_contents(page: Page) -> list[str | None]:
    """Candidate id in each rank slot, left (least preferred) to right (rank 1, most preferred)."""
    return page.locator('[data-testid="rank-slot"]').evaluate_all(
        """els => els.map(e => {
            const c = e.querySelector('[data-testid="candidate"]');
            return c ? c.dataset.candidateId : null;
        })"""
    )


def expect_slots(page: Page, expected: list[str | None], timeout: float = 5_000) -> None:
    """Wait until the slots hold `expected` (left to right), then check it."""
    page.wait_for_function(
        """expected => JSON.stringify([...document.querySelectorAll('[data-testid="rank-slot"]')]
            .map(e => e.querySelector('[data-testid="candidate"]')?.dataset.candidateId ?? null))
            === JSON.stringify(expected)""",
        arg=expected,
        timeout=timeout,
    )
    assert slot_contents(page) == expected


def trajectory_ids(page: Page) -> dict[str, int]:
    return {
        cid: int(tid)
        for cid, tid in page.locator('[data-testid="candidate"]').evaluate_all(
            "els => els.map(e => [e.dataset.candidateId, e.dataset.trajectoryId])"
        )
    }


# ------------------------------------------------------------------ by mouse


def rank_by_mouse(page: Page, order_lowest_first: list[str]) -> Submitted:
    """Drag the candidates into the slots (lowest left), then press Submit."""
    query_id, _ = current_query(page)
    tids = trajectory_ids(page)
    slots = page.locator('[data-testid="rank-slot"]')
    for position, cid in enumerate(order_lowest_first):
        box = page.locator(f'[data-testid="candidate"][data-candidate-id="{cid}"]')
        expect(box).to_have_attribute("data-rankable", "true", timeout=STEP_TIMEOUT_MS)
        drag(page, box, slots.nth(position))
        expect(slots.nth(position).locator('[data-testid="candidate"]')).to_have_attribute(
            "data-candidate-id", cid
        )
    assert slot_contents(page) == order_lowest_first
    submit = page.get_by_test_id("submit")
    expect(submit).to_be_enabled()
    submit.click()
    wait_new_query(page, query_id)
    return Submitted(query_id, list(reversed(order_lowest_first)), tids)


def consent_and_instructions_by_mouse(page: Page) -> None:
    wait_step(page, "consent")
    page.get_by_test_id("consent-agree").click()
    wait_step(page, "instructions")
    page.get_by_test_id("instructions-done").click()
    wait_step(page, "ranking")


def answer_questionnaire_by_mouse(page: Page, pick: int = 3) -> dict[str, int]:
    """Click one radio per Likert item: value min + (pick + item number) mod scale."""
    wait_step(page, "questionnaire")
    items = page.locator('[data-testid^="likert-"]')
    answers: dict[str, int] = {}
    for i in range(items.count()):
        item = items.nth(i)
        item_id = (item.get_attribute("data-testid") or "")[len("likert-") :]
        radios = item.locator('input[type="radio"]')
        choice = (pick + i) % radios.count()
        radios.nth(choice).check()
        answers[item_id] = int(radios.nth(choice).get_attribute("value") or "-1")
    page.get_by_test_id("submit").click()
    page.wait_for_function(
        "() => document.querySelector('main[data-step]')?.dataset.step !== 'questionnaire'"
    )
    return answers


def block_rank_by_mouse(page: Page, reverse: bool = False) -> list[str]:
    wait_step(page, "block_ranking")
    ids = page.locator('[data-testid="block-item"]').evaluate_all(
        "els => els.map(e => e.dataset.trialId)"
    )
    order = list(reversed(ids)) if reverse else list(ids)
    slots = page.locator('[data-testid="block-slot"]')
    for position, tid in enumerate(order):
        drag(
            page,
            page.locator(f'[data-testid="block-item"][data-trial-id="{tid}"]'),
            slots.nth(position),
        )
    page.get_by_test_id("submit").click()
    page.wait_for_function(
        "() => document.querySelector('main[data-step]')?.dataset.step !== 'block_ranking'"
    )
    return list(reversed(order))


# --------------------------------------------------------------- by keyboard


def tab_to(page: Page, selector: str, *, max_presses: int = 120, backwards: bool = False) -> int:
    """Press Tab until the focused element matches `selector` (what a keyboard user does);
    returns how many presses it took."""
    key = "Shift+Tab" if backwards else "Tab"
    for presses in range(max_presses):
        if page.evaluate(
            "s => !!document.activeElement && document.activeElement.matches(s)", selector
        ):
            return presses
        page.keyboard.press(key)
    raise AssertionError(f"{selector} never got the keyboard focus after {max_presses} Tab presses")


def offered_order(page: Page, item_attr: str = "data-candidate-id") -> list[str]:
    """The boxes in the order they were offered (the unranked pool's order)."""
    return page.locator(f".pool [{item_attr}]").evaluate_all(
        f"els => els.map(e => e.getAttribute('{item_attr}'))"
    )


def expected_focus_after_placing(offered: list[str], placed: set[str], moved: str) -> str | None:
    """After a box goes from the pool into the ranking, focus moves to the next unranked box in
    the offered order (wrapping around), or on to Submit (None) when all are placed."""
    start = offered.index(moved)
    for step in range(1, len(offered) + 1):
        candidate = offered[(start + step) % len(offered)]
        if candidate not in placed:
            return candidate
    return None


def focus_outline(page: Page) -> dict[str, Any]:
    """The focused element's outline, to check that keyboard focus is visible."""
    return page.evaluate(
        """() => {
            const s = getComputedStyle(document.activeElement);
            return {style: s.outlineStyle, width: parseFloat(s.outlineWidth)};
        }"""
    )


def rank_by_keyboard(page: Page, order_lowest_first: list[str]) -> Submitted:
    """Focus each candidate with Tab, play it (Enter), give it its rank with the number key
    (1 = most preferred, the rightmost slot); returns after Submit, pressed with Enter."""
    query_id, _ = current_query(page)
    tids = trajectory_ids(page)
    offered = offered_order(page)
    k = len(order_lowest_first)
    placed: set[str] = set()
    for position, cid in enumerate(order_lowest_first):
        box = page.locator(f'[data-testid="candidate"][data-candidate-id="{cid}"]')
        expect(box).to_have_attribute("data-rankable", "true", timeout=STEP_TIMEOUT_MS)
        tab_to(page, f'[data-box-main="{cid}"]')
        outline = focus_outline(page)
        assert outline["style"] != "none" and outline["width"] >= 2, outline
        page.keyboard.press("Enter")
        page.keyboard.press(str(k - position))
        slot = page.locator('[data-testid="rank-slot"]').nth(position)
        expect(slot).to_have_attribute("data-rank", str(k - position))
        expect(slot.locator('[data-testid="candidate"]')).to_have_attribute(
            "data-candidate-id", cid
        )
        placed.add(cid)
        # focus moves on: to the next unranked box, or to Submit once all are placed
        nxt = expected_focus_after_placing(offered, placed, cid)
        focused = f'[data-box-main="{nxt}"]' if nxt else '[data-testid="submit"]'
        page.wait_for_function("s => document.activeElement?.matches(s)", arg=focused)
    assert slot_contents(page) == order_lowest_first
    page.keyboard.press("Enter")
    wait_new_query(page, query_id)
    return Submitted(query_id, list(reversed(order_lowest_first)), tids)


def press_button_by_keyboard(page: Page, test_id: str) -> None:
    tab_to(page, f'[data-testid="{test_id}"]')
    page.keyboard.press("Enter")


def finish_trial_by_mouse(page: Page) -> None:
    """Finish this trial, answering its question (it asks first)."""
    page.get_by_test_id("finish-trial").click()
    page.get_by_test_id("finish-trial-confirm").click()


def finish_trial_by_keyboard(page: Page) -> None:
    press_button_by_keyboard(page, "finish-trial")
    # The question takes the buttons' place, with focus on its way back.
    page.wait_for_function("() => document.activeElement?.textContent === 'Keep ranking'")
    press_button_by_keyboard(page, "finish-trial-confirm")


def answer_questionnaire_by_keyboard(page: Page, pick: int = 5) -> dict[str, int]:
    """Tab into each radio group, Space selects its first value, ArrowRight moves up the scale."""
    wait_step(page, "questionnaire")
    items = page.locator('[data-testid^="likert-"]')
    answers: dict[str, int] = {}
    for i in range(items.count()):
        item = items.nth(i)
        item_id = (item.get_attribute("data-testid") or "")[len("likert-") :]
        n = item.locator('input[type="radio"]').count()
        tab_to(page, f'[data-testid="likert-{item_id}"] input[type="radio"]')
        page.keyboard.press("Space")
        for _ in range((pick + i) % n):
            page.keyboard.press("ArrowRight")
        checked = item.locator('input[type="radio"]:checked')
        answers[item_id] = int(checked.get_attribute("value") or "-1")
    press_button_by_keyboard(page, "submit")
    page.wait_for_function(
        "() => document.querySelector('main[data-step]')?.dataset.step !== 'questionnaire'"
    )
    return answers


def block_rank_by_keyboard(page: Page) -> list[str]:
    wait_step(page, "block_ranking")
    ids = page.locator('[data-testid="block-item"]').evaluate_all(
        "els => els.map(e => e.dataset.trialId)"
    )
    for position, tid in enumerate(ids):
        tab_to(page, f'[data-box-main="{tid}"]')
        page.keyboard.press(str(len(ids) - position))  # rank 1 = most preferred = rightmost
    press_button_by_keyboard(page, "submit")
    page.wait_for_function(
        "() => document.querySelector('main[data-step]')?.dataset.step !== 'block_ranking'"
    )
    return list(reversed(ids))


# ------------------------------------------------------------------ exports


def csv_rows(text: str) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(text)))


def rankings_from_export(rows: list[dict[str, str]]) -> dict[str, list[str]]:
    """query id -> candidate ids most preferred first, from the long rankings table."""
    by_query: dict[str, list[tuple[int, str]]] = {}
    for row in rows:
        by_query.setdefault(row["query_id"], []).append((int(row["rank"]), row["candidate_id"]))
    return {q: [cid for _, cid in sorted(pairs)] for q, pairs in by_query.items()}
