"""``b2f study serve`` prints links that open the study (issue 37): the bare address answers 400
``missing_id``, the printed local link reaches the participant's first page. SQLite, Flask test client."""

from __future__ import annotations

from server_support import make_config

from study.server import create_app
from study.server.cli import serve_links

pytest_plugins = ("server_fixtures",)  # package_dir: the factory's package
BASE = "http://127.0.0.1:8765"


def test_serve_prints_a_link_that_opens_the_study(package_dir, tmp_path):
    app = create_app(make_config(package_dir, f"sqlite:///{tmp_path / 'db.sqlite3'}", tmp_path))
    client = app.test_client()
    bare = client.get("/")
    assert bare.status_code == 400 and b"missing_id" in bare.data  # what serve used to point at
    lines = serve_links(BASE, allow_local=True)
    local = next(word for line in lines for word in line.split() if word.endswith("/local"))
    page = client.get(local.removeprefix(BASE), follow_redirects=True)
    assert page.status_code == 200 and b"missing_id" not in page.data
    assert "docs/participant_api.md" in lines[-1] and "PROLIFIC_PID" in lines[-1]
    assert not any("/local" in line for line in serve_links(BASE, allow_local=False))
    app.extensions["b2f_study_db.engine"].dispose()
