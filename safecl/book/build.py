"""The book pipeline behind ``make book``: train what is missing, execute the notebooks, build.

1. every run of the studies the chapters read (:func:`~safecl.book.chapters.book_studies`,
   from the registry :mod:`safecl.studies`) that is not finished is trained, study by study and
   stage by stage, each study's choice written between its stages (the run cache of
   :mod:`safecl.grid.specs`: finished runs are reused, half-done ones resumed), so that
   no notebook trains anything;
   the authors' published logs, the first paper's and the follow-up study's, are located, or
   fetched into the cache when missing (:mod:`safecl.reference`; offline, the chapters say how
   to get them);
2. each notebook of ``notebooks/`` is executed with papermill into ``book/generated/`` with the
   profile's parameters; a notebook whose inputs (its source, its parameters, the logs it reads
   and the library's source) are unchanged since its last execution is not executed again
   (unless a video its page links is missing); the videos no page links are deleted;
3. ``jupyter-book build`` with warnings as errors; the path of ``index.html`` is printed.

On a cluster, step 1 is ``safecl grid --profile paper --backend ray --address auto``; this
pipeline then finds every run finished and only executes and builds.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from safecl.config import PROFILES
from safecl.book import parameters as PA
from safecl.grid.backends import BACKENDS, run_grid, summarize
from safecl.book.chapters import NotebookJob, book_studies, notebook_jobs, takes
from safecl.paths import project_root
from safecl.runfolder import PROGRESS_NAME


def _library_fingerprint(root: Path) -> str:
    digest = hashlib.sha256()
    for path in sorted((root / "safecl").rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _job_key(job: NotebookJob, root: Path, parameters: dict, results: Path, library: str,
             published: bool = False, followup: bool = False, profile: str = "paper") -> str:
    digest = hashlib.sha256()
    digest.update((root / "notebooks" / f"{job.source}.ipynb").read_bytes())
    found = {"parameters": parameters, "title": job.title, "published_logs": published}
    if takes(job.source, PA.FOLLOWUP_DIR):  # only the chapters that read the follow-up's logs
        found["followup_logs"] = followup
    digest.update(json.dumps(found, sort_keys=True).encode())
    digest.update(library.encode())
    for spec in job.reads(profile, results):
        progress = spec.folder(results) / PROGRESS_NAME
        digest.update(spec.hash.encode())
        digest.update(progress.read_bytes() if progress.exists() else b"missing")
    from safecl.studies import choice_path

    for name in job.studies:  # a study's choice is an input of the chapters that read it
        choice = choice_path(results, name)
        digest.update(choice.read_bytes() if choice.exists() else b"no choice")
    for pattern in job.read_globs:
        for path in sorted(root.glob(pattern)):
            digest.update(path.relative_to(root).as_posix().encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


_VIDEO_SRC = re.compile(r'src="\.\./\.\./videos/([^"/]+)"')


def referenced_videos(notebook: Path) -> set[str]:
    """The video files an executed chapter's outputs link (``src="../../videos/<name>"``)."""
    if not notebook.exists():
        return set()
    found = set()
    for cell in json.loads(notebook.read_text(encoding="utf-8")).get("cells", []):
        for output in cell.get("outputs", []):
            html = output.get("data", {}).get("text/html", "")
            found |= set(_VIDEO_SRC.findall("".join(html) if isinstance(html, list) else html))
    return found


def prune_videos(videos: Path, keep: set[str], log=print) -> list[str]:
    """Delete the files of ``videos`` that no page links (``keep``): the book ships no stale
    video (of an agent a chapter no longer films, or one a run of the chapter elsewhere left)."""
    removed = sorted(p.name for p in videos.glob("*") if p.is_file() and p.name not in keep) \
        if videos.is_dir() else []
    for name in removed:
        (videos / name).unlink()
    if removed:
        log(f"book: removed {len(removed)} video(s) no page links: {', '.join(removed)}")
    return removed


def _hide_machine_paths(path: Path, root: Path) -> None:
    """Keep this machine's paths out of an executed chapter and its downloadable source.

    Papermill's injected-parameters cell is removed from the page (the chapter states its
    profile, scale and results folder itself, relative to the repository), and the input and
    output paths papermill records in the notebook's metadata are made relative to ``root``.
    """
    import nbformat

    notebook = nbformat.read(path, as_version=4)
    for cell in notebook.cells:
        tags = cell.metadata.setdefault("tags", [])
        if "injected-parameters" in tags and "remove-cell" not in tags:
            tags.append("remove-cell")
    recorded = notebook.metadata.get("papermill", {})
    for key in ("input_path", "output_path"):
        if recorded.get(key):
            recorded[key] = _relative(Path(recorded[key]), root)
    nbformat.write(notebook, path)


def _relative(path: Path, root: Path) -> str:
    try:
        return path.resolve().relative_to(root.resolve()).as_posix()
    except ValueError:
        return path.name


def _notebook_path(path: Path, root: Path) -> str:
    """A notebook parameter for a folder: relative to ``notebooks/`` (the kernel's working
    folder) when inside the repository, so the executed notebook holds no machine path."""
    path = path.resolve()
    try:
        return Path("..", path.relative_to(root.resolve())).as_posix()
    except ValueError:
        return str(path)


def _retitle(path: Path, title: str) -> None:
    """Replace the first Markdown heading of an executed notebook with ``title``."""
    import nbformat

    notebook = nbformat.read(path, as_version=4)
    for cell in notebook.cells:
        if cell.cell_type == "markdown" and cell.source.startswith("# "):
            _, _, rest = cell.source.partition("\n")
            cell.source = f"# {title}\n{rest}"
            break
    nbformat.write(notebook, path)


def execute_notebooks(profile: str, results: Path, reference: Path | None, root: Path,
                      log=print, train: bool = True, published: bool | None = None,
                      followup: bool = False) -> list[str]:
    """Execute each notebook whose inputs changed; returns the names executed.

    ``reference`` is passed to the notebooks only when given (else they look in the usual
    places themselves); ``published`` and ``followup`` say whether the published logs and the
    follow-up study's were found, which changes the chapters and so is part of the execution
    key of each notebook that reads them.
    """
    import papermill

    out_dir = root / "book" / "generated"
    out_dir.mkdir(parents=True, exist_ok=True)
    keys_file = out_dir / ".execution-keys.json"
    keys = json.loads(keys_file.read_text()) if keys_file.exists() else {}
    library = _library_fingerprint(root)
    videos = out_dir / "media" / "videos"
    executed = []
    for job in notebook_jobs(profile):
        known = {PA.PROFILE: profile, PA.RESULTS_DIR: _notebook_path(results, root),
                 PA.REFERENCE_DIR: _notebook_path(reference, root) if reference else None,
                 PA.TRAIN_MISSING: train,
                 PA.MEDIA_DIR: _notebook_path(videos, root)}
        parameters: dict[str, Any] = {**{p.name: v for p, v in known.items() if takes(job.source, p)},
                                      **job.parameters}
        if published is None:
            published = reference is not None
        key = _job_key(job, root, parameters, results, library, published, followup, profile)
        target = out_dir / f"{job.output}.ipynb"
        films = takes(job.source, PA.MEDIA_DIR)
        missing = films and not all((videos / name).exists() for name in referenced_videos(target))
        if keys.get(job.output) == key and target.exists() and not missing:
            log(f"book: {job.output} unchanged, not executed again")
            continue
        start = time.perf_counter()
        log(f"book: executing notebooks/{job.source}.ipynb -> {target.relative_to(root)}")
        papermill.execute_notebook(
            str(root / "notebooks" / f"{job.source}.ipynb"), str(target), parameters=parameters,
            kernel_name="python3", cwd=str(root / "notebooks"), progress_bar=False,
        )
        _hide_machine_paths(target, root)
        if job.title:
            _retitle(target, job.title)
        log(f"book: {job.output} done in {time.perf_counter() - start:.0f} s")
        keys[job.output] = key
        keys_file.write_text(json.dumps(keys, indent=1))
        executed.append(job.output)
    linked = set()
    for job in notebook_jobs(profile):
        if takes(job.source, PA.MEDIA_DIR):
            linked |= referenced_videos(out_dir / f"{job.output}.ipynb")
    prune_videos(videos, linked, log)
    return executed


def build_html(root: Path) -> Path:
    """``jupyter-book build`` with warnings as errors; returns the path of ``index.html``."""
    (root / "book" / "generated" / "media").mkdir(parents=True, exist_ok=True)  # html_extra_path
    # A page that glues values from the executed notebooks is read again on every build: Sphinx
    # rebuilds only the pages whose own file changed, which would leave it showing the numbers
    # (and linking the images) of an earlier execution.
    for page in sorted((root / "book").glob("*.md")):
        if "{glue}" in page.read_text():
            os.utime(page)
    exe = Path(sys.executable).with_name("jupyter-book")
    cmd = [str(exe), "build", str(root), "-W", "-q"]
    result = subprocess.run(cmd, cwd=root, capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(f"jupyter-book build failed:\n{result.stdout[-4000:]}\n{result.stderr[-4000:]}")
    return root / "_build" / "html" / "index.html"


def _published_logs(reference: str | Path | None, log=print, source: str = "published") -> Path | None:
    """A verified copy of the published logs (``source="followup"``: the follow-up study's),
    fetched into the cache when there is none.

    A failed fetch (offline, a bad checksum, a cut-off download) is reported and the book is
    built all the same: its comparison sections then say how to get the logs. A named copy
    (``--reference`` or the source's environment variable) that is incomplete is an error.
    """
    from safecl import reference as ref

    logs = ref.SOURCES[source]
    found = ref.find_logs(reference, source=logs)
    if found is None:
        try:
            found = ref.fetch(log=lambda m: log(f"book: {m}"), source=logs)
        except ref.ReferenceLogsError as exc:
            log(f"book: the {logs.what} are not available ({exc}); "
                "the chapters' comparisons with them are left out")
            return None
    log(f"book: {logs.what}: {found}")
    return found


TRAIN_CHOICES = ("auto", "yes", "no")
NEVER_TRAINED_BY_DEFAULT = ("paper",)
"""Profiles whose runs ``make book`` does not train unless told (``--train yes``): the paper
study is hours of machine time, run with ``safecl grid --profile paper`` (resumable) and
committed; the book is built from what is there."""


def resolve_train(profile: str, train: str | bool) -> bool:
    """``--train auto|yes|no`` for ``profile``: auto trains every profile but the paper's."""
    if isinstance(train, bool):
        return train
    if train not in TRAIN_CHOICES:
        raise ValueError(f"--train must be one of {', '.join(TRAIN_CHOICES)}, got {train!r}")
    return train == "yes" or (train == "auto" and profile not in NEVER_TRAINED_BY_DEFAULT)


def build_book(profile: str = "paper", results: str | Path | None = None,
               reference: str | Path | None = None, backend: str = "local",
               max_parallel: int | None = None, address: str | None = None, log=print,
               train: str | bool = "auto") -> Path:
    if profile not in PROFILES:
        raise ValueError(f"unknown profile {profile!r}; choose from {tuple(PROFILES)}")
    train = resolve_train(profile, train)
    root = project_root()
    results = Path(results) if results else root / "results" / profile
    start = time.perf_counter()
    published = _published_logs(reference, log)
    followup_logs = _published_logs(None, log, source="followup")
    from safecl.studies import get_study

    studies = [get_study(name) for name in book_studies(profile)]
    count = len({spec.hash for study in studies for spec in study.runs(profile, results)})
    log(f"book: profile {profile!r}, studies {', '.join(s.name for s in studies)}: {count} runs "
        f"in {results}")
    if train:
        def run(specs):
            return run_grid(specs, results, backend=backend, max_parallel=max_parallel,
                            address=address, report=log, report_every=60.0)

        outcomes = [o for study in studies for o in study.train(profile, results, run)]
        log(f"book: runs: {summarize(outcomes)}")
        if any(o.state != "finished" and o.state != "cached" for o in outcomes):
            raise RuntimeError("not every run finished; rerun `make book` to continue")
    else:
        for study in studies:  # a study whose runs are all there records its choice
            study.derive(profile, results)
        log(f"book: nothing trained (profile {profile!r}); the chapters show the finished runs "
            "and name the others")
    execute_notebooks(profile, results, Path(reference) if reference else None, root, log=log,
                      train=train, published=published is not None,
                      followup=followup_logs is not None)
    index = build_html(root)
    log(f"book: built in {time.perf_counter() - start:.0f} s: {index}")
    for what, found in (("the authors' published logs", published), ("the follow-up's logs", followup_logs)):
        if found is None:  # said at the start too, but a reader looks at the end of the output
            log(f"book: built without {what}: the chapters' comparisons with them are left out "
                "(`safecl reference fetch --help` says how to get them)")
    return index


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m safecl.book.build",
        description="Train missing runs, execute the notebooks with papermill, build the HTML book.")
    parser.add_argument("--profile", default="paper",
                        help=f"one of {', '.join(PROFILES)} (default paper: the paper's scale)")
    parser.add_argument("--results", default=None, help="results folder (default results/<profile>)")
    parser.add_argument("--reference", default=None,
                        help="folder of the authors' published logs (default: $SAFECL_REFERENCE_DIR, "
                             "../shared/reference/published-logs when present, else the cache, "
                             "fetched when missing; see `safecl reference --help`)")
    parser.add_argument("--backend", default="local", help=f"one of {', '.join(BACKENDS)}")
    parser.add_argument("--address", default=None, help="Ray address for --backend ray")
    parser.add_argument("--max-parallel", type=int, default=None)
    parser.add_argument("--train", choices=TRAIN_CHOICES, default="auto",
                        help="train the missing runs first? auto (default): yes for smoke and "
                        "quick, no for paper (hours: `safecl grid --profile paper` makes them); "
                        "no: build the chapters from the finished runs, which name the others")
    parser.add_argument("--no-train", dest="train", action="store_const", const="no",
                        help="the same as --train no")
    args = parser.parse_args(argv)
    try:
        build_book(args.profile, args.results, args.reference, args.backend, args.max_parallel,
                   args.address, train=args.train)
    except (ValueError, RuntimeError) as exc:
        parser.exit(2, f"make book: error: {exc}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
