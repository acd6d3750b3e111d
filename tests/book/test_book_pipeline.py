"""The book pipeline's helpers that keep machine paths out of the executed chapters."""

from __future__ import annotations

import nbformat

from safecl.book import build as book


def test_injected_parameters_and_recorded_paths_are_kept_off_the_page(tmp_path):
    notebook = nbformat.v4.new_notebook()
    notebook.metadata["papermill"] = {"input_path": str(tmp_path / "notebooks" / "results.ipynb"),
                                      "output_path": "/elsewhere/chapter.ipynb"}
    injected = nbformat.v4.new_code_cell('results_dir = "/home/someone/results"')
    injected.metadata["tags"] = ["injected-parameters"]
    notebook.cells = [nbformat.v4.new_code_cell("x = 1"), injected]
    path = tmp_path / "chapter.ipynb"
    nbformat.write(notebook, path)
    book._hide_machine_paths(path, tmp_path)
    written = nbformat.read(path, as_version=4)
    cells = written.cells
    assert written.metadata["papermill"] == {"input_path": "notebooks/results.ipynb",
                                             "output_path": "chapter.ipynb"}
    assert cells[1].metadata["tags"] == ["injected-parameters", "remove-cell"]
    assert "tags" not in cells[0].metadata or "remove-cell" not in cells[0].metadata["tags"]


def test_notebook_parameters_are_relative_to_the_notebooks_folder(tmp_path):
    root = tmp_path / "repo"
    (root / "results" / "quick").mkdir(parents=True)
    assert book._notebook_path(root / "results" / "quick", root) == "../results/quick"
    outside = tmp_path / "mirror"
    assert book._notebook_path(outside, root) == str(outside.resolve())


def test_the_book_keeps_only_the_videos_a_page_links(tmp_path):
    page = nbformat.v4.new_notebook()
    page.cells.append(nbformat.v4.new_code_cell(outputs=[nbformat.v4.new_output(
        "display_data", data={"text/html": '<video src="../../videos/ant-cpo.mp4" controls></video>'})]))
    executed = tmp_path / "watch.ipynb"
    nbformat.write(page, executed)
    assert book.referenced_videos(executed) == {"ant-cpo.mp4"}
    assert book.referenced_videos(tmp_path / "never-executed.ipynb") == set()
    videos = tmp_path / "videos"
    videos.mkdir()
    for name in ("ant-cpo.mp4", "ant-ppo-lag.mp4", "halfcheetah-cpo-ewc.mp4"):
        (videos / name).write_bytes(b"x")
    said = []
    assert book.prune_videos(videos, book.referenced_videos(executed), said.append) == [
        "ant-ppo-lag.mp4", "halfcheetah-cpo-ewc.mp4"]
    assert sorted(p.name for p in videos.iterdir()) == ["ant-cpo.mp4"]
    assert "removed 2 video(s)" in said[0]
    assert book.prune_videos(tmp_path / "none", set()) == []
