"""Profile the answer path of the HIT server in one process (cProfile, Flask test client).

N participants enter and start; then every trial is answered as the page sends it (one request:
the answers with the trial's ``play`` and ``ended`` events); the profile covers only those
``POST answers`` requests. Prints the top functions by cumulative time and
the CPU ms per request.

    .venv/bin/python bench/profile_answers.py --db sqlite --participants 20
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import secrets
import shutil
import tempfile
import time
from pathlib import Path

import bench_server

from study.server import create_app


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participants", type=int, default=20)
    parser.add_argument("--db", default="sqlite", help="sqlite, or a database URL")
    parser.add_argument("--top", type=int, default=30)
    parser.add_argument("--no-profile", action="store_true", help="only the CPU ms per request, unprofiled")
    args = parser.parse_args(argv)
    factory = bench_server._load("study_package_factory")
    with tempfile.TemporaryDirectory(prefix="b2f-prof-") as tmpdir:
        tmp = Path(tmpdir)
        package = factory.write_package(tmp / "package", shutil.which("ffmpeg"))
        url = f"sqlite:///{tmp / 'p.sqlite3'}" if args.db == "sqlite" else args.db
        app = create_app({"PACKAGE_DIR": str(package), "DATABASE_URL": url, "SECRET_KEY": "p",
                          "INSTANCE_PATH": str(tmp / "instance")})
        people = []
        for i in range(args.participants):
            c = app.test_client()
            token = c.get(f"/?local=prof-{i}").headers["Location"].split("/")[2]
            state = c.get(f"/api/s/{token}/state").get_json()
            h = {"X-CSRF-Token": state["csrf_token"]}
            for path, body in (("device", {"width": 1600, "height": 1000}), ("consent", {"agree": True}), ("start", {})):
                assert c.post(f"/api/s/{token}/{path}", json=body, headers=h).status_code == 200
            people.append((c, token, h, state))
        prof = cProfile.Profile()
        cpu = {"answers": [0.0, 0]}

        def post(c, path: str, body: dict, h: dict, code: int) -> None:  # noqa: ANN001 - test client
            t0 = time.process_time()
            assert c.post(path, json=body, headers=h).status_code == code
            cpu[path.rsplit("/", 1)[1]][0] += time.process_time() - t0
            cpu[path.rsplit("/", 1)[1]][1] += 1

        if not args.no_profile:
            prof.enable()
        for c, token, h, state in people:
            for t in state["trials"]:
                events = [{"trial": t["trial"], "type": "play", "key": secrets.token_hex(12), "data": {"n": 1}},
                          {"trial": t["trial"], "type": "ended", "key": secrets.token_hex(12),
                           "data": {"covered": 1.0, "wall_ms": 1100, "n": 1}}]
                items = [{"trial": t["trial"], "question": q["id"], "response": "slightly_a", "rt_ms": 900,
                          "key": secrets.token_hex(12)} for q in state["questions"]]
                post(c, f"/api/s/{token}/answers", {"answers": items, "events": events}, h, 201)  # the page's form
        prof.disable()
        app.extensions["b2f_study_db.engine"].dispose()
    for kind, (seconds, n) in cpu.items():
        print(f"POST {kind}: {n} requests, {1000 * seconds / n:.2f} CPU ms per request"
              f" ({'unprofiled' if args.no_profile else 'profiled'}, in-process test client)")
    if not args.no_profile:
        pstats.Stats(prof).sort_stats("cumulative").print_stats(args.top)
        pstats.Stats(prof).sort_stats("tottime").print_stats(args.top)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
