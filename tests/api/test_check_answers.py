"""The answer to a device check or a comprehension attempt shows that very run's result.

A client shows the document a POST answers with; it must not need a reload to
see why its device failed or which questions were wrong.
"""

from __future__ import annotations

from factories import Researcher, app_client, make_settings, protocol_yaml, start_participant

CHECKS = """
device_check: {min_width: 1000, min_height: 700, pointer: [mouse], test_clip: false}
comprehension:
  max_attempts: 3
  questions:
    - {id: left, text: "Least liked goes?", options: [left, right], correct: left}
    - {id: fav, text: "The favorite is?", options: [kept, ranked], correct: kept}
"""

SMALL = {
    "viewport_width": 800,
    "viewport_height": 600,
    "pointer": ["mouse"],
    "can_play": True,
    "user_agent": "test",
}


def test_the_answers_show_the_run_just_made(database_url: str, tmp_path) -> None:
    with app_client(make_settings(database_url, tmp_path)) as client:
        researcher = Researcher(client)
        study = researcher.create_study(protocol_yaml(questionnaire=False, extra=CHECKS))
        (created,) = researcher.add_participants(study["id"], count=1)
        p = start_participant(client, created["token"])
        assert p.doc["step"] == "device_check"
        assert p.doc["device_check"]["problems"] == []

        failed = p._ok(p.post("/api/v1/session/device-check", SMALL))
        assert failed["step"] == "device_check"
        (problem,) = failed["device_check"]["problems"]
        assert "1000 × 700" in problem and "800 × 600" in problem
        assert p.session()["device_check"]["problems"] == [problem]

        wide = {**SMALL, "viewport_width": 1200, "viewport_height": 800}
        assert p._ok(p.post("/api/v1/session/device-check", wide))["step"] == "consent"
        p.consent()
        first = p.instructions_done()["comprehension"]
        assert (first["attempt"], first["wrong"]) == (1, [])

        answer = {"answers": {"left": "right", "fav": "kept"}}
        again = p._ok(p.post("/api/v1/session/comprehension", answer))
        assert again["step"] == "comprehension"
        assert (again["comprehension"]["attempt"], again["comprehension"]["wrong"]) == (2, ["left"])
        assert p.session()["comprehension"] == again["comprehension"]

        answer = {"answers": {"left": "left", "fav": "ranked"}}
        third = p._ok(p.post("/api/v1/session/comprehension", answer))["comprehension"]
        assert (third["attempt"], third["wrong"]) == (3, ["fav"])
