"""Locust scenario of the floor app (``bench/floor_app.py``): each user posts one small JSON body,
waits ``B2F_FLOOR_WAIT_S``, and stops after ``B2F_FLOOR_REQUESTS`` requests; locust quits when every
user is done."""

from __future__ import annotations

import os
import secrets

import gevent
from locust import FastHttpUser, task
from locust.exception import StopUser

REQUESTS = int(os.environ.get("B2F_FLOOR_REQUESTS", "100"))
USERS = int(os.environ.get("B2F_USERS", "50"))
WAIT_S = float(os.environ.get("B2F_FLOOR_WAIT_S", "0.1"))
_done = {"n": 0}


class FloorUser(FastHttpUser):
    @task
    def post_rows(self) -> None:
        for _ in range(REQUESTS):
            self.client.post("/floor", json={"key": secrets.token_hex(12)}, name="POST floor")
            gevent.sleep(WAIT_S)
        _done["n"] += 1
        if _done["n"] >= USERS:
            gevent.spawn_later(0.5, self.environment.runner.quit)
        raise StopUser()
