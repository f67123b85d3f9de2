"""Fixtures of the ``test_server_*`` files, loaded with ``pytest_plugins = ("server_fixtures",)``.

``db_url`` is parametrized over SQLite and a real PostgreSQL server (``B2F_TEST_POSTGRES_URL`` or a
throwaway cluster, see ``pg_cluster.py``), so every route test runs on both. The ``app``'s test client checks every ``/api/`` response against
``docs/openapi.yaml`` (``server_contract.py``).
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path

import pg_cluster
import pytest
from conftest import require
from server_contract import ContractClient
from server_support import make_config
from study_package_factory import write_package

from study.server import create_app


@pytest.fixture(scope="session")
def package_dir(tmp_path_factory: pytest.TempPathFactory, ffmpeg_exe: str) -> Path:
    """A small valid package: 8 clips x 2 experiments, both side orders, catches, practice."""
    return write_package(tmp_path_factory.mktemp("package"), ffmpeg_exe)


@pytest.fixture(scope="session")
def pg_admin_url():
    """Admin URL of a PostgreSQL server for this test session."""
    url = os.environ.get("B2F_TEST_POSTGRES_URL")
    if url:
        yield url
        return
    ok, why = pg_cluster.can_start()
    require(ok, why)
    try:
        cluster = pg_cluster.throwaway_cluster()
        url = cluster.__enter__()
    except Exception as exc:  # noqa: BLE001 - any failure to start means "no PostgreSQL here"
        require(False, f"could not start a throwaway PostgreSQL cluster: {exc}")
    try:
        yield url
    finally:
        cluster.__exit__(None, None, None)


@pytest.fixture(params=["sqlite", "postgres"])
def db_url(request: pytest.FixtureRequest, tmp_path: Path):
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'study.sqlite3'}"
        return
    admin = request.getfixturevalue("pg_admin_url")
    name = f"b2f_test_{secrets.token_hex(6)}"
    url = pg_cluster.create_database(admin, name)
    yield url
    pg_cluster.drop_database(admin, name)


@pytest.fixture
def app(package_dir: Path, db_url: str, tmp_path: Path):
    app = create_app(make_config(package_dir, db_url, tmp_path))
    app.test_client_class = ContractClient  # every /api/ response is checked against docs/openapi.yaml
    yield app
    app.extensions["b2f_study_db.engine"].dispose()


@pytest.fixture
def client(app):
    return app.test_client()


