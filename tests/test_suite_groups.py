"""The suite's own scheduling under ``make test`` (``tests/conftest.py``): each file on one
pytest-xdist worker, the kernel files together, and the longest groups handed out first.

A pytest of its own, on two workers, over a few empty test files laid out as the real ones are,
with this suite's ``conftest.py``. (pytest-xdist 3.8 under pytest 9 dropped every group without
a word: the smoke book was built twice, once on each worker.)
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

HERE = Path(__file__).resolve().parent


def test_files_stay_on_one_worker_and_the_kernel_group_goes_first(tmp_path):
    shutil.copy(HERE / "conftest.py", tmp_path / "conftest.py")
    files = {
        "test_a_quick.py": "",
        "test_b_slow.py": "import pytest\npytestmark = pytest.mark.slow\n",
        "test_book.py": "",
        "test_notebooks.py": "",
    }
    for name, head in files.items():
        body = "".join(f"def test_{i}():\n    pass\n" for i in range(6))
        (tmp_path / name).write_text(head + body)
    result = subprocess.run(
        [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-n", "2", "--dist",
         "loadgroup", "--no-loadscope-reorder", "-v", "-o", "markers=slow"],
        cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout[-2000:]
    ran = re.findall(r"^\[(gw\d)\] \[\s*\d+%\] PASSED (\S+?)::", result.stdout, re.M)
    assert len(ran) == 24, result.stdout[-2000:]
    workers = defaultdict(set)
    for worker, name in ran:
        workers[name].add(worker)
    assert all(len(w) == 1 for w in workers.values()), dict(workers)
    assert workers["test_book.py"] == workers["test_notebooks.py"]  # the kernel group
    first = {}
    for worker, name in ran:
        first.setdefault(worker, name)
    # the kernel group and the slow file are the two handed out first, one to each worker
    assert set(first.values()) == {"test_book.py", "test_b_slow.py"}, first
