"""Run-folder files: what a failed write leaves behind and says."""

from __future__ import annotations

import pytest


def test_a_failed_write_names_its_file(tmp_path, monkeypatch):
    """A full disk fails the write to an open file, which names no file: the message must."""
    import builtins
    import errno

    from safecl.runfolder import describe_os_error
    from safecl.runfolder.files import atomic_write_bytes

    real_open = builtins.open

    class Full:
        def __init__(self, fh):
            self.fh = fh

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.fh.close()

        def write(self, data):
            raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(builtins, "open", lambda *a, **k: Full(real_open(*a, **k)))
    target = tmp_path / "status.json"
    with pytest.raises(OSError) as caught:
        atomic_write_bytes(target, b"{}")
    assert describe_os_error(caught.value) == f"No space left on device: {target}"
    assert not target.with_name("status.json.tmp").exists()  # nothing half-written left behind

