"""Quiet imports: the banner a C extension prints at import is dropped, anything else still shows."""

import os
import subprocess
import sys

import pytest

from visrl.core import native


def test_banner_dropped_other_lines_and_errors_kept(tmp_path, monkeypatch, capfd):
    # a module that prints like pybullet (straight to fd 2, past sys.stderr), then something real
    (tmp_path / "noisy_ext.py").write_text(
        "import os\nos.write(2, b'pybullet build time: Jan 29 2025 23:17:20\\n')\nos.write(2, b'real warning\\n')\n"
    )
    (tmp_path / "broken_ext.py").write_text(
        "import os\nos.write(2, b'about to fail\\n')\nraise ImportError('no lib')\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    native.import_quietly("noisy_ext", native.PYBULLET_BANNER)
    with pytest.raises(ImportError, match="no lib"):
        native.import_quietly("broken_ext", native.PYBULLET_BANNER)
    err = capfd.readouterr().err
    assert "pybullet build time" not in err
    assert "real warning" in err and "about to fail" in err
    os.write(2, b"fd 2 restored\n")
    assert "fd 2 restored" in capfd.readouterr().err


def test_pybullet_imports_without_its_banner():
    code = "from visrl.core.native import import_pybullet; import_pybullet().getAPIVersion()"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert proc.stderr == "" and proc.stdout == ""
