"""The compiled kernels' disk cache is keyed by the package's source (visrl.core.compiled)."""

from pathlib import Path

from numba.core import config

from visrl.core import compiled


def test_the_kernels_cache_in_the_folder_of_this_source():
    from visrl.room.loop import drive

    key = compiled.source_fingerprint()[:16]
    folder = Path(config.CACHE_DIR)
    assert folder.name.endswith(key)
    # the room loop calls compiled functions of other modules, which numba's own check would miss
    assert Path(drive._cache._cache_path).is_relative_to(folder)


def test_numba_cache_dir_is_respected_and_other_sources_folders_are_removed(tmp_path, monkeypatch):
    monkeypatch.setattr(config, "CACHE_DIR", config.CACHE_DIR)  # restored after the test
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    stale = tmp_path / "visrl-0123456789abcdef"
    (stale / "room").mkdir(parents=True)
    keep = tmp_path / "other-project"
    keep.mkdir()
    folder = compiled.use_source_keyed_cache()
    assert folder == tmp_path / f"visrl-{compiled.source_fingerprint()[:16]}"
    assert config.CACHE_DIR == str(folder)
    assert not stale.exists() and keep.exists()
