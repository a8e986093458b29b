"""Reloads, favorites across iterations, the predicted best, lost connections, other input.

Each test starts a fresh quick-pilot participant and goes straight to the
first ranking screen.
"""

from __future__ import annotations

import json

import pytest
from e2e_env import Server
from e2e_helpers import (
    consent_and_instructions_by_mouse,
    csv_rows,
    current_query,
    drag,
    expect_slots,
    rank_by_mouse,
    slot_contents,
    wait_new_query,
    wait_step,
)
from playwright.sync_api import BrowserContext, Page, Route, expect

pytestmark = pytest.mark.e2e


def _start(page: Page, make_study) -> tuple[object, dict]:  # type: ignore[no-untyped-def]
    study = make_study("quick-pilot", n=1)
    participant = study.participants[0]
    page.goto(participant["url"])
    consent_and_instructions_by_mouse(page)
    return study, participant


def _rankings_export(server: Server, study_id: int) -> list[dict[str, str]]:
    with server.admin() as admin:
        return csv_rows(admin.get(f"/api/v1/studies/{study_id}/export/rankings.csv").text)


def test_reload_mid_trial_lands_on_the_same_query_and_arrangement(
    page: Page, server: Server, make_study
) -> None:
    _, participant = _start(page, make_study)
    rank_by_mouse(page, current_query(page)[1])  # one ranking done: iteration 2 is pending
    query_id, ids = current_query(page)
    slots = page.locator('[data-testid="rank-slot"]')
    drag(page, page.locator(f'[data-candidate-id="{ids[2]}"]'), slots.nth(0))
    drag(page, page.locator(f'[data-candidate-id="{ids[0]}"]'), slots.nth(2))
    arrangement: list[str | None] = [ids[2], None, ids[0]]
    expect_slots(page, arrangement)

    page.reload()
    wait_step(page, "ranking")
    assert current_query(page) == (query_id, ids)
    assert slot_contents(page) == arrangement
    expect(page.get_by_test_id("iteration")).to_contain_text("Query 2 of at most 3")

    # A closed tab reopened later resumes the same way.
    page.goto("about:blank")
    page.goto(participant["url"])
    wait_step(page, "ranking")
    assert current_query(page) == (query_id, ids)
    assert slot_contents(page) == arrangement
    with server.participant(participant["token"]) as api:
        assert api.get("/api/v1/session").json()["query"]["id"] == query_id


def test_favorite_survives_iterations_and_reloads(page: Page, server: Server, make_study) -> None:
    study, participant = _start(page, make_study)
    _, ids = current_query(page)
    first = page.locator(f'[data-testid="candidate"][data-candidate-id="{ids[1]}"]')
    favorite_tid = first.get_attribute("data-trajectory-id")
    drag(page, first, page.get_by_test_id("favorite"))
    favorite = page.get_by_test_id("favorite-item")
    expect(favorite).to_have_attribute("data-trajectory-id", str(favorite_tid))
    # The copy inside the favorite box is not a candidate, and the candidate stays in the pool.
    expect(page.get_by_test_id("favorite").locator('[data-testid="candidate"]')).to_have_count(0)
    expect(page.locator('[data-testid="candidate"]')).to_have_count(3)

    rank_by_mouse(page, ids)
    expect(favorite).to_have_attribute("data-trajectory-id", str(favorite_tid))
    page.get_by_test_id("play-favorite").click()
    viewer = page.get_by_test_id("viewer")
    expect(viewer).to_have_attribute("data-kind", "favorite")
    expect(viewer).to_have_attribute("data-trajectory-id", str(favorite_tid))

    page.reload()
    wait_step(page, "ranking")
    expect(page.get_by_test_id("favorite-item")).to_have_attribute(
        "data-trajectory-id", str(favorite_tid)
    )

    # Replacing it: one favorite at a time.
    _, ids2 = current_query(page)
    second = page.locator(f'[data-testid="candidate"][data-candidate-id="{ids2[0]}"]')
    second_tid = second.get_attribute("data-trajectory-id")
    second.locator('[data-testid="make-favorite"]').click()
    expect(page.get_by_test_id("favorite-item")).to_have_attribute(
        "data-trajectory-id", str(second_tid)
    )
    with server.participant(participant["token"]) as api:
        doc = api.get("/api/v1/session").json()
    assert doc["favorite"]["trajectory_id"] == int(str(second_tid))
    with server.admin() as admin:
        changes = csv_rows(admin.get(f"/api/v1/studies/{study.id}/export/favorites.csv").text)
    assert [int(r["trajectory_id"]) for r in changes] == [
        int(str(favorite_tid)),
        int(str(second_tid)),
    ]


def test_predicted_best_plays_the_servers_item_and_is_logged(
    page: Page, server: Server, make_study
) -> None:
    study, _ = _start(page, make_study)
    rank_by_mouse(page, current_query(page)[1])
    page.get_by_test_id("predicted-best").click()
    viewer = page.get_by_test_id("viewer")
    expect(viewer).to_have_attribute("data-kind", "predicted_best")
    with server.admin() as admin:
        views = csv_rows(admin.get(f"/api/v1/studies/{study.id}/export/predicted_best.csv").text)
        rankings = csv_rows(admin.get(f"/api/v1/studies/{study.id}/export/rankings.csv").text)
        # The play is held with the viewing records and sent within 10 s (or with the next
        # submit), so it is waited for.
        for _ in range(150):
            plays = csv_rows(admin.get(f"/api/v1/studies/{study.id}/export/plays.csv").text)
            if plays:
                break
            page.wait_for_timeout(100)
    assert len(views) == 1
    # The item shown is the one the belief after the first ranking predicts.
    assert viewer.get_attribute("data-trajectory-id") == views[0]["trajectory_id"]
    assert {r["predicted_best_after"] for r in rankings} == {views[0]["trajectory_id"]}
    assert [(p["kind"], p["trajectory_id"]) for p in plays] == [
        ("predicted_best", views[0]["trajectory_id"])
    ]
    expect(page.get_by_test_id("viewer-caption")).to_contain_text("Predicted best")


def test_offline_submit_shows_a_banner_and_is_sent_once_when_back(
    page: Page, context: BrowserContext, server: Server, make_study
) -> None:
    study, _ = _start(page, make_study)
    query_id, ids = current_query(page)
    slots = page.locator('[data-testid="rank-slot"]')
    for i, cid in enumerate(ids):
        drag(page, page.locator(f'[data-candidate-id="{cid}"]'), slots.nth(i))
    context.set_offline(True)
    page.get_by_test_id("submit").click()
    banner = page.get_by_test_id("connection-banner")
    expect(banner).to_be_visible()
    expect(banner).to_contain_text("Connection lost")
    expect(page.get_by_test_id("submit")).to_be_disabled()  # no second submit meanwhile
    page.wait_for_timeout(1500)  # a few retries fail while offline
    context.set_offline(False)
    wait_new_query(page, query_id)
    expect(banner).to_be_hidden()
    rows = [r for r in _rankings_export(server, study.id) if r["query_id"] == query_id]
    assert len(rows) == 3
    assert [r["candidate_id"] for r in sorted(rows, key=lambda r: int(r["rank"]))] == ids[::-1]


def test_a_lost_response_is_resent_with_the_same_event_id_and_applied_once(
    page: Page, server: Server, make_study
) -> None:
    study, _ = _start(page, make_study)
    query_id, ids = current_query(page)
    bodies: list[dict] = []

    def lose_first_answer(route: Route) -> None:
        bodies.append(json.loads(route.request.post_data or "{}"))
        if len(bodies) == 1:
            route.fetch()  # the server receives and applies it ...
            route.abort("connectionreset")  # ... but the answer never arrives
        else:
            route.continue_()

    page.route("**/api/v1/session/rankings", lose_first_answer)
    slots = page.locator('[data-testid="rank-slot"]')
    for i, cid in enumerate(ids):
        drag(page, page.locator(f'[data-candidate-id="{cid}"]'), slots.nth(i))
    page.get_by_test_id("submit").click()
    wait_new_query(page, query_id)
    assert len(bodies) == 2
    assert bodies[0] == bodies[1]  # same client_event_id, same ranking
    rows = [r for r in _rankings_export(server, study.id) if r["query_id"] == query_id]
    assert len(rows) == 3  # applied once
    assert {r["client_event_id"] for r in rows} == {bodies[0]["client_event_id"]}


def test_a_reload_during_an_unanswered_submit_resends_it_once(
    page: Page, server: Server, make_study
) -> None:
    study, _ = _start(page, make_study)
    query_id, ids = current_query(page)
    seen: list[dict] = []
    held: list[Route] = []

    def outage(route: Route) -> None:
        seen.append(json.loads(route.request.post_data or "{}"))
        if len(seen) == 1:
            route.fetch()  # applied on the server, but the answer is lost ...
            route.abort("connectionreset")
        else:
            held.append(route)  # ... and the retries hang until the page is reloaded

    page.route("**/api/v1/session/rankings", outage)
    slots = page.locator('[data-testid="rank-slot"]')
    for i, cid in enumerate(ids):
        drag(page, page.locator(f'[data-candidate-id="{cid}"]'), slots.nth(i))
    expect_slots(page, list(ids))
    page.get_by_test_id("submit").click()
    expect(page.get_by_test_id("connection-banner")).to_be_visible()
    page.unroute("**/api/v1/session/rankings")
    page.reload()
    wait_step(page, "ranking")
    # The server had applied it, so the page shows the next query and never ranks twice.
    wait_new_query(page, query_id)
    rows = [r for r in _rankings_export(server, study.id) if r["query_id"] == query_id]
    assert len(rows) == 3
    assert {r["client_event_id"] for r in rows} == {seen[0]["client_event_id"]}
    assert all(body == seen[0] for body in seen)


def test_a_submit_pending_at_reload_is_resent_with_its_event_id(
    page: Page, server: Server, make_study
) -> None:
    """The tab closes before the ranking reached the server: the reopened page sends it."""
    study, participant = _start(page, make_study)
    query_id, ids = current_query(page)
    seen: list[dict] = []
    page.route(
        "**/api/v1/session/rankings",
        lambda route: (seen.append(json.loads(route.request.post_data or "{}")), route.abort()),
    )
    slots = page.locator('[data-testid="rank-slot"]')
    for i, cid in enumerate(ids):
        drag(page, page.locator(f'[data-candidate-id="{cid}"]'), slots.nth(i))
    expect_slots(page, list(ids))
    page.get_by_test_id("submit").click()
    expect(page.get_by_test_id("connection-banner")).to_be_visible()
    assert _rankings_export(server, study.id) == []
    page.unroute("**/api/v1/session/rankings")
    page.goto("about:blank")
    page.goto(participant["url"])
    wait_step(page, "ranking")
    wait_new_query(page, query_id)
    rows = [r for r in _rankings_export(server, study.id) if r["query_id"] == query_id]
    assert {r["client_event_id"] for r in rows} == {seen[0]["client_event_id"]}
    assert [r["candidate_id"] for r in sorted(rows, key=lambda r: int(r["rank"]))] == ids[::-1]


def test_submit_is_enabled_only_when_every_slot_is_filled_and_reset_empties_them(
    page: Page, make_study
) -> None:
    _start(page, make_study)
    _, ids = current_query(page)
    slots = page.locator('[data-testid="rank-slot"]')
    expect(slots).to_have_count(3)
    # Numbered as in the export: rank 1 (most preferred) is the rightmost slot.
    assert [slots.nth(i).get_attribute("data-rank") for i in range(3)] == ["3", "2", "1"]
    submit = page.get_by_test_id("submit")
    for i, cid in enumerate(ids):
        expect(submit).to_be_disabled()
        drag(page, page.locator(f'[data-candidate-id="{cid}"]'), slots.nth(i))
    expect(submit).to_be_enabled()
    # Dropping a ranked box on another slot swaps the two.
    drag(page, page.locator(f'[data-candidate-id="{ids[0]}"]'), slots.nth(2))
    expect_slots(page, [ids[2], ids[1], ids[0]])
    page.get_by_test_id("reset").click()
    expect_slots(page, [None, None, None])
    expect(page.get_by_test_id("candidate")).to_have_count(3)
    expect(submit).to_be_disabled()


def test_playwright_drag_to_works_for_outside_checks(page: Page, make_study) -> None:
    """Checks outside the project may use Locator.drag_to, which moves in a single step."""
    _start(page, make_study)
    query_id, ids = current_query(page)
    slots = page.locator('[data-testid="rank-slot"]')
    for i, cid in enumerate(ids):
        page.locator(f'[data-testid="candidate"][data-candidate-id="{cid}"]').drag_to(slots.nth(i))
    expect_slots(page, list(ids))
    page.get_by_test_id("submit").click()
    wait_new_query(page, query_id)


def test_touch_press_and_drag_ranks_on_a_tablet(browser, server: Server, make_study) -> None:  # type: ignore[no-untyped-def]
    """A touch screen: press and hold a box, drag it to a slot (real touch events over CDP)."""
    context = browser.new_context(
        has_touch=True, is_mobile=True, viewport={"width": 1024, "height": 1366}
    )
    page = context.new_page()
    try:
        _start(page, make_study)
        _, ids = current_query(page)
        cdp = context.new_cdp_session(page)
        slots = page.locator('[data-testid="rank-slot"]')

        def touch(kind: str, x: float, y: float) -> None:
            points = [] if kind == "touchEnd" else [{"x": x, "y": y}]
            cdp.send("Input.dispatchTouchEvent", {"type": kind, "touchPoints": points})

        # A tap plays the clip.
        box = page.locator(f'[data-testid="candidate"][data-candidate-id="{ids[0]}"]')
        b = box.bounding_box()
        assert b is not None
        page.touchscreen.tap(b["x"] + b["width"] / 2, b["y"] + 18)
        expect(page.get_by_test_id("viewer")).to_have_attribute("data-kind", "candidate")

        for i, cid in enumerate(ids):
            box = page.locator(f'[data-testid="candidate"][data-candidate-id="{cid}"]')
            box.scroll_into_view_if_needed()
            slots.nth(i).scroll_into_view_if_needed()
            b, t = box.bounding_box(), slots.nth(i).bounding_box()
            assert b is not None and t is not None
            x0, y0 = b["x"] + b["width"] / 2, b["y"] + 18
            x1, y1 = t["x"] + t["width"] / 2, t["y"] + t["height"] / 2
            touch("touchStart", x0, y0)
            page.wait_for_timeout(300)  # press and hold
            for k in range(1, 11):
                touch("touchMove", x0 + (x1 - x0) * k / 10, y0 + (y1 - y0) * k / 10)
            touch("touchEnd", x1, y1)
            expect(slots.nth(i).locator('[data-testid="candidate"]')).to_have_attribute(
                "data-candidate-id", cid
            )
        expect(page.get_by_test_id("submit")).to_be_enabled()
    finally:
        context.close()


def test_a_stale_second_tab_adopts_the_current_query_instead_of_ranking_twice(
    page: Page, context: BrowserContext, server: Server, make_study
) -> None:
    study, participant = _start(page, make_study)
    query_id, ids = current_query(page)
    other = context.new_page()
    other.goto(participant["url"])
    wait_step(other, "ranking")
    assert current_query(other)[0] == query_id

    page.bring_to_front()  # a hidden tab cancels drags, as a person cannot drag in one
    rank_by_mouse(page, ids)  # the first tab answers the query
    other.bring_to_front()
    slots = other.locator('[data-testid="rank-slot"]')
    for i, cid in enumerate(ids[::-1]):
        drag(other, other.locator(f'[data-candidate-id="{cid}"]'), slots.nth(i))
    other.get_by_test_id("submit").click()  # ... and the stale tab tries too: 409
    wait_new_query(other, query_id)
    assert current_query(other)[0] == current_query(page)[0]
    expect(other.get_by_test_id("live-assertive")).to_contain_text("already moved on")
    rows = [r for r in _rankings_export(server, study.id) if r["query_id"] == query_id]
    assert [r["candidate_id"] for r in sorted(rows, key=lambda r: int(r["rank"]))] == ids[::-1]
    other.close()


def test_declining_consent_ends_the_session_without_a_code(page: Page, make_study) -> None:
    study = make_study("quick-pilot", n=1)
    page.goto(study.participants[0]["url"])
    wait_step(page, "consent")
    page.get_by_test_id("consent-decline").click()
    page.get_by_test_id("consent-decline-confirm").click()
    wait_step(page, "done")
    expect(page.get_by_role("heading", level=1)).to_have_text("Thank you for your time")
    expect(page.get_by_test_id("completion-code")).to_have_count(0)
    page.reload()
    wait_step(page, "done")


def test_an_unknown_link_says_so(page: Page, server: Server) -> None:
    page.goto(f"{server.url}/p/not-a-real-token")
    wait_step(page, "error")
    expect(page.get_by_role("alert")).to_contain_text("This study link is not valid")
