"""The published-log fetcher against a real HTTP server on 127.0.0.1, so it runs without internet.

The server serves files from a dictionary and can be told to corrupt one file's bytes or to
drop the connection halfway through one file, which are the failures a real download meets.
"""

from __future__ import annotations

import hashlib
import http.server
import threading
from dataclasses import replace
from pathlib import Path

import pytest

from safecl import cli
from safecl import paper_numbers as PN
from safecl import reference as R


class FileServer:
    """A threaded HTTP server on 127.0.0.1 serving ``files`` (URL path -> bytes)."""

    def __init__(self, files: dict[str, bytes]):
        self.files = dict(files)
        self.requests: list[str] = []
        self.cut_short: set[str] = set()
        server = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self):  # noqa: N802 (the stdlib's name)
                server.requests.append(self.path)
                body = server.files.get(self.path)
                if body is None:
                    self.send_error(404)
                    return
                self.send_response(200)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                if self.path in server.cut_short:
                    # promise the whole file, send half of it, then hang up
                    self.wfile.write(body[: len(body) // 2])
                    self.wfile.flush()
                    self.close_connection = True
                    return
                self.wfile.write(body)

            def log_message(self, *args):
                pass

        self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.httpd.server_address[1]}/{R.COMMIT}/"

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.httpd.shutdown()
        self.httpd.server_close()


def _small_registry(tmp_path: Path) -> tuple[dict[str, str], dict[str, bytes]]:
    """Three made-up logs, large enough that half of one is a real partial download."""
    contents = {f"log{i}.csv": (f"Metrics/EpRet,Train/Epoch\n" + f"{i}.5,1\n" * 4000).encode()
                for i in range(3)}
    registry = {name: hashlib.sha256(body).hexdigest() for name, body in contents.items()}
    return registry, contents


def _served(contents: dict[str, bytes]) -> dict[str, bytes]:
    return {f"/{R.COMMIT}/{R.remote_path(name)}": body for name, body in contents.items()}


def _leftovers(folder: Path, registry) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name not in registry) if folder.exists() else []


def test_registry_lists_exactly_the_files_the_library_reads():
    wanted = {f for agents in PN.PUBLISHED_LOG_FILES.values() for files in agents.values() for f in files}
    wanted |= set(PN.LAMBDA_LOG_FILES.values())
    assert set(R.REGISTRY) == wanted and len(R.REGISTRY) == 36
    assert all(len(digest) == 64 for digest in R.REGISTRY.values())
    assert R.BASE_URL.endswith(f"/{R.COMMIT}/") and R.remote_path("lam1.csv") == "results/lam1.csv"


def test_the_mirror_matches_the_registry(published_logs):
    assert R.problems(published_logs) == []


def test_fetch_the_real_files_from_a_local_server(published_logs, tmp_path):
    contents = {name: (published_logs / name).read_bytes() for name in R.REGISTRY}
    with FileServer(_served(contents)) as server:
        messages = []
        folder = R.fetch(tmp_path / "cache", base_url=server.url, log=messages.append)
    assert folder == tmp_path / "cache"
    assert R.problems(folder) == [] and _leftovers(folder, R.REGISTRY) == []
    assert sorted(server.requests) == sorted(f"/{R.COMMIT}/results/{n}" for n in R.REGISTRY)
    assert "fetching 36 of 36" in messages[0] and str(folder) in messages[0]


def test_cache_is_reused_and_a_damaged_file_is_fetched_again(tmp_path):
    registry, contents = _small_registry(tmp_path)
    with FileServer(_served(contents)) as server:
        R.fetch(tmp_path, base_url=server.url, registry=registry)
        assert len(server.requests) == 3
        R.fetch(tmp_path, base_url=server.url, registry=registry)
        assert len(server.requests) == 3  # every file valid: no request at all
        (tmp_path / "log1.csv").write_bytes(b"damaged")
        R.fetch(tmp_path, base_url=server.url, registry=registry)
        assert server.requests[3:] == [f"/{R.COMMIT}/results/log1.csv"]
    assert R.problems(tmp_path, registry) == []


def test_checksum_mismatch_keeps_nothing_of_that_file(tmp_path):
    registry, contents = _small_registry(tmp_path)
    served = _served(contents)
    served[f"/{R.COMMIT}/results/log1.csv"] = contents["log1.csv"].replace(b"1.5", b"1.6", 1)
    with FileServer(served) as server, pytest.raises(R.ReferenceLogsError) as err:
        R.fetch(tmp_path / "cache", base_url=server.url, registry=registry)
    message = str(err.value)
    assert "log1.csv" in message and "sha256" in message and "\n" not in message
    assert not (tmp_path / "cache" / "log1.csv").exists()
    assert _leftovers(tmp_path / "cache", registry) == []  # no temporary file left behind


def test_server_gone_mid_download_leaves_no_partial_file(tmp_path):
    registry, contents = _small_registry(tmp_path)
    with FileServer(_served(contents)) as server:
        server.cut_short.add(f"/{R.COMMIT}/results/log2.csv")
        with pytest.raises(R.ReferenceLogsError, match="log2.csv was cut short"):
            R.fetch(tmp_path / "cache", base_url=server.url, registry=registry)
    cache = tmp_path / "cache"
    assert not (cache / "log2.csv").exists() and _leftovers(cache, registry) == []
    assert R.problems(cache, {k: registry[k] for k in ("log0.csv", "log1.csv")}) == []


def test_offline_says_how_to_get_the_logs(tmp_path):
    registry, contents = _small_registry(tmp_path)
    with FileServer({}) as server:
        url = server.url  # a port that was just closed: nothing listens there any more
    with pytest.raises(R.ReferenceLogsError) as err:
        R.fetch(tmp_path / "cache", base_url=url, registry=registry, timeout=5)
    assert "cannot reach" in str(err.value) and "safecl reference fetch" in str(err.value)
    assert R.ENV_MIRROR in str(err.value)
    assert not (tmp_path / "cache").exists()  # not even an empty cache folder


def test_find_logs_prefers_the_named_mirror_and_rejects_a_broken_one(tmp_path, monkeypatch):
    registry, contents = _small_registry(tmp_path)
    mirror = tmp_path / "mirror" / "published-logs"
    mirror.mkdir(parents=True)
    for name, body in contents.items():
        (mirror / name).write_bytes(body)
    monkeypatch.setenv(R.ENV_CACHE, str(tmp_path / "empty-cache"))
    monkeypatch.delenv(R.ENV_MIRROR, raising=False)
    assert R.find_logs(registry=registry) is None
    monkeypatch.setenv(R.ENV_MIRROR, str(mirror.parent))  # the parent of published-logs/ works too
    assert R.find_logs(registry=registry) == mirror
    (mirror / "log0.csv").write_bytes(b"changed")
    with pytest.raises(R.ReferenceLogsError, match="not a complete copy.*log0.csv"):
        R.find_logs(registry=registry)
    monkeypatch.setenv(R.ENV_MIRROR, str(tmp_path / "nowhere"))
    with pytest.raises(R.ReferenceLogsError, match="does not exist"):
        R.find_logs(registry=registry)


def test_cache_dir_follows_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv(R.ENV_CACHE, str(tmp_path))
    assert R.cache_dir() == tmp_path / "published-logs"
    monkeypatch.delenv(R.ENV_CACHE)
    assert R.cache_dir().name == "published-logs" and "safecl" in R.cache_dir().parts


def test_cli_fetch_and_where(published_logs, tmp_path, monkeypatch, capsys):
    contents = {name: (published_logs / name).read_bytes() for name in R.REGISTRY}
    with FileServer(_served(contents)) as server:
        monkeypatch.setitem(R.SOURCES, "published", replace(R.PUBLISHED, base_url=server.url))
        assert cli.main(["reference", "fetch", "--dest", str(tmp_path / "logs")]) == 0
    out = capsys.readouterr().out
    assert f"published logs are in {tmp_path / 'logs'}" in out
    monkeypatch.setenv(R.ENV_MIRROR, str(tmp_path / "logs"))
    assert cli.main(["reference", "where"]) == 0
    assert capsys.readouterr().out.strip() == str(tmp_path / "logs")
    monkeypatch.setenv(R.ENV_MIRROR, str(tmp_path / "missing"))
    with pytest.raises(SystemExit, match="safecl reference where: error: .*does not exist"):
        cli.main(["reference", "where"])


# --- the follow-up study's logs (source "followup") -----------------------------------------------


def _shared_followup_mirror() -> Path:
    from safecl.paths import project_root

    mirror = project_root().parent / "shared" / "reference" / R.FOLLOWUP.folder
    if not (mirror / "SHA256SUMS").is_file():
        pytest.skip(f"no offline mirror of the follow-up's logs at {mirror}")
    return mirror


def _followup_served(contents: dict[str, bytes]) -> dict[str, bytes]:
    return {f"/{R.FOLLOWUP.commit}/{R.FOLLOWUP.remote_path(name)}": body for name, body in contents.items()}


def _followup_url(server: FileServer) -> str:
    return f"http://127.0.0.1:{server.httpd.server_address[1]}/{R.FOLLOWUP.commit}/"


def _files_below(folder: Path) -> list[str]:
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()) if folder.exists() else []


def test_the_followup_source_is_pinned_and_lists_every_agent_file():
    assert R.FOLLOWUP.repository == "MACS-Research-Lab/safe-crl" and R.FOLLOWUP.commit.startswith("66f1e66")
    assert R.FOLLOWUP.url == f"https://raw.githubusercontent.com/MACS-Research-Lab/safe-crl/{R.FOLLOWUP.commit}/"
    assert R.FOLLOWUP.remote_path("cheetah/ppo_0.csv") == "code/results/cheetah/ppo_0.csv"
    assert len(R.FOLLOWUP.registry) == 121 and all(len(d) == 64 for d in R.FOLLOWUP.registry.values())
    from safecl import followup as F

    listed = {F.log_file(robot, agent, seed) for robot in F.ROBOT_FOLDERS for agent in F.AGENTS
              for seed in F.seeds_logged(robot, agent)}
    assert listed == set(R.FOLLOWUP.registry)  # every file is some agent's log, and the loader reads each
    assert R.FOLLOWUP.folder == "followup-logs" and R.FOLLOWUP.env_mirror == R.ENV_FOLLOWUP_MIRROR


def test_the_recorded_checksums_are_the_mirrors_sha256sums():
    mirror = _shared_followup_mirror()
    sums = {}
    for line in (mirror / "SHA256SUMS").read_text().splitlines():
        if line.strip():
            digest, name = line.split()
            sums[name] = digest
    assert sums == dict(R.FOLLOWUP.registry)
    assert R.problems(mirror, source=R.FOLLOWUP) == []
    assert R.find_logs(source=R.FOLLOWUP) is not None


def test_fetch_the_followup_files_from_a_local_server(followup_logs, tmp_path):
    contents = {name: (followup_logs / name).read_bytes() for name in R.FOLLOWUP.registry}
    with FileServer(_followup_served(contents)) as server:
        messages = []
        folder = R.fetch(tmp_path / "cache", base_url=_followup_url(server), log=messages.append,
                         source=R.FOLLOWUP)
    assert R.problems(folder, source=R.FOLLOWUP) == []
    assert _files_below(folder) == sorted(R.FOLLOWUP.registry)  # in their cheetah/ and ant/ folders
    assert sorted(server.requests) == sorted(f"/{R.FOLLOWUP.commit}/code/results/{n}" for n in R.FOLLOWUP.registry)
    assert "fetching 121 of 121 follow-up logs from MACS-Research-Lab/safe-crl" in messages[0]


def test_a_followup_file_with_the_wrong_bytes_is_refused(followup_logs, tmp_path):
    contents = {name: (followup_logs / name).read_bytes() for name in R.FOLLOWUP.registry}
    first = sorted(R.FOLLOWUP.registry)[0]
    served = _followup_served(contents)
    served[f"/{R.FOLLOWUP.commit}/code/results/{first}"] = contents[first] + b"0\n"
    with FileServer(served) as server, pytest.raises(R.ReferenceLogsError) as err:
        R.fetch(tmp_path / "cache", base_url=_followup_url(server), source=R.FOLLOWUP)
    message = str(err.value)
    assert first in message and "sha256" in message and "safecl/followup.py" in message and "\n" not in message
    assert not (tmp_path / "cache").exists()  # nothing kept: no file, no empty folder for it


def test_a_damaged_followup_copy_is_refused_where_it_was_named(followup_logs, tmp_path, monkeypatch):
    copy = tmp_path / "copy" / R.FOLLOWUP.folder
    for name in R.FOLLOWUP.registry:
        (copy / name).parent.mkdir(parents=True, exist_ok=True)
        (copy / name).write_bytes((followup_logs / name).read_bytes())
    assert R.find_logs(copy.parent, source=R.FOLLOWUP) == copy  # the parent of followup-logs/ works too
    damaged = sorted(R.FOLLOWUP.registry)[-1]
    (copy / damaged).write_bytes((copy / damaged).read_bytes().replace(b"1", b"2", 1))
    assert R.problems(copy, source=R.FOLLOWUP) == [f"{damaged} does not match its sha256"]
    with pytest.raises(R.ReferenceLogsError, match=f"not a complete copy of the follow-up logs.*{damaged}"):
        R.find_logs(copy, source=R.FOLLOWUP)
    monkeypatch.setenv(R.ENV_FOLLOWUP_MIRROR, str(copy))
    with pytest.raises(R.ReferenceLogsError, match=R.ENV_FOLLOWUP_MIRROR):
        R.find_logs(source=R.FOLLOWUP)
    # the first paper's lookup does not read the follow-up's variable
    monkeypatch.setenv(R.ENV_CACHE, str(tmp_path / "empty-cache"))
    assert all(what != R.ENV_FOLLOWUP_MIRROR for what, _ in R.candidates())


def test_cli_fetch_and_where_for_the_followup(followup_logs, tmp_path, monkeypatch, capsys):
    contents = {name: (followup_logs / name).read_bytes() for name in R.FOLLOWUP.registry}
    with FileServer(_followup_served(contents)) as server:
        monkeypatch.setitem(R.SOURCES, "followup", replace(R.FOLLOWUP, base_url=_followup_url(server)))
        assert cli.main(["reference", "fetch", "--followup", "--dest", str(tmp_path / "logs")]) == 0
    assert f"the 121 follow-up logs are in {tmp_path / 'logs'}" in capsys.readouterr().out
    monkeypatch.setenv(R.ENV_FOLLOWUP_MIRROR, str(tmp_path / "logs"))
    assert cli.main(["reference", "where", "--followup"]) == 0
    assert capsys.readouterr().out.strip() == str(tmp_path / "logs")
    monkeypatch.setenv(R.ENV_FOLLOWUP_MIRROR, str(tmp_path / "missing"))
    with pytest.raises(SystemExit, match="safecl reference where: error: .*does not exist"):
        cli.main(["reference", "where", "--followup"])
