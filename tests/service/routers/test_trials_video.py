"""A trial's head-camera video: posted with the result, checked at the boundary (base64, the
WebM header, the size cap), stored in the result's transaction and served as video/webm."""

from __future__ import annotations

from typing import Any

import pytest
from fastapi.testclient import TestClient

from planner.contract.trials import VIDEO_MAX_BYTES
from tests.service.factories import b64, result, screwdriver, table_dump, trial, webm_bytes


def _leased(client: TestClient) -> tuple[int, str]:
    mid = client.post("/models", json=screwdriver()).json()["id"]
    tid = client.post("/trials", json=trial(mid)).json()["id"]
    claimed = client.post("/workers/claim", json={"worker_id": "w", "lease_s": 30}).json()
    assert claimed["trial"]["id"] == tid
    return int(tid), str(claimed["lease_token"])


def _post(client: TestClient, tid: int, token: str, video: Any) -> Any:
    body = {**result(), "video": video}
    return client.post(f"/trials/{tid}/result", json={"lease_token": token, "result": body})


def test_a_posted_video_is_served_as_webm_and_named_by_its_type_in_the_result(
    client: TestClient,
) -> None:
    tid, token = _leased(client)
    data = webm_bytes()
    r = _post(client, tid, token, b64(data))
    assert r.status_code == 200, r.text
    assert r.json()["result"]["video"] == "video/webm"
    assert client.get(f"/trials/{tid}").json()["result"]["video"] == "video/webm"
    got = client.get(f"/trials/{tid}/video")
    assert got.status_code == 200 and got.headers["content-type"] == "video/webm"
    assert got.content == data
    # The same result again is the idempotent no-op; the video is stored once.
    assert _post(client, tid, token, b64(data)).status_code == 200
    assert client.get(f"/trials/{tid}/video").content == data


def test_a_trial_without_a_video_is_404_on_its_video(client: TestClient) -> None:
    tid, token = _leased(client)
    assert client.get(f"/trials/{tid}/video").status_code == 404  # no result yet
    assert _post(client, tid, token, None).status_code == 200
    assert client.get(f"/trials/{tid}").json()["result"]["video"] is None
    r = client.get(f"/trials/{tid}/video")
    assert r.status_code == 404 and r.json()["field"] == "video"
    assert client.get("/trials/999/video").status_code == 404


@pytest.mark.parametrize(
    ("video", "status", "says"),
    [
        ("not base64!", 422, "is not valid base64"),
        (b64(b"\x89PNG\r\n\x1a\n" + bytes(64)), 422, "no EBML header"),
        # An EBML file of another DocType (Matroska, not WebM).
        (b64(b"\x1a\x45\xdf\xa3\x9f\x42\x82\x88matroska" + bytes(32)), 422, "DocType b'matroska'"),
        (b64(b"\x1a\x45\xdf\xa3" + bytes(VIDEO_MAX_BYTES)), 413, f"at most {VIDEO_MAX_BYTES}"),
    ],
)
def test_a_bad_video_is_refused_naming_the_field_and_stores_nothing(
    client: TestClient, db_url: str, video: str, status: int, says: str
) -> None:
    tid, token = _leased(client)
    before = table_dump(db_url)
    r = _post(client, tid, token, video)
    assert r.status_code == status, r.text
    assert r.json()["field"] == "result.video"
    assert says in r.json()["detail"]
    assert table_dump(db_url) == before
    assert client.get(f"/trials/{tid}").json()["status"] == "leased"


def test_the_video_goes_with_its_trial(client: TestClient, db_url: str) -> None:
    """Deleting the model deletes its trials and, by the foreign key, their videos."""
    tid, token = _leased(client)
    assert _post(client, tid, token, b64(webm_bytes())).status_code == 200
    mid = client.get(f"/trials/{tid}").json()["model_id"]
    assert client.delete(f"/models/{mid}").status_code in (200, 204)
    assert table_dump(db_url)["trial_videos"] == []
