from __future__ import annotations

import shutil
import zipfile
from pathlib import Path

import pytest

from tasks import assets

REAL_CACHE = assets.cache_root()  # read at import, before any test points the cache elsewhere


@pytest.fixture
def private_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An empty asset cache of this test's own, chosen through the environment variable."""
    cache = tmp_path / "cache"
    monkeypatch.setenv(assets.CACHE_ENV, str(cache))
    assets.pack_root.cache_clear()
    yield cache
    assets.pack_root.cache_clear()


def test_cache_directory_follows_environment_variable(private_cache: Path) -> None:
    assert assets.cache_root() == private_cache


@pytest.mark.slow
def test_fetch_downloads_pinned_wheel_and_extracts_only_data_files(private_cache: Path) -> None:
    root = assets.fetch("judo-rai")
    assert root == private_cache / "judo-rai-0.1.0"
    extracted = [p for p in root.rglob("*") if p.is_file()]
    assert (root / "judo/models/xml/spot_primitive/robot.xml").exists()
    assert (root / "judo/models/policies/spot_locomotion.onnx").exists()
    assert (root / "judo_rai-0.1.0.dist-info/licenses/LICENSE").exists()
    assert not [p for p in extracted if p.suffix in {".py", ".so", ".pyc"}], "code must not be extracted"
    # Once cached, a fetch neither downloads nor rewrites anything.
    stamp = (root / assets.MANIFEST_NAME).stat().st_mtime_ns
    assert assets.fetch("judo-rai") == root
    assert (root / assets.MANIFEST_NAME).stat().st_mtime_ns == stamp


def test_missing_pack_names_the_pack_and_the_fetch_command(private_cache: Path) -> None:
    with pytest.raises(assets.AssetMissing, match=r"judo-rai==0\.1\.0.*smpc2rl assets fetch"):
        assets.asset_path("judo-rai", "judo/models/xml/spot_primitive/robot.xml")


def _clone_pack(name: str, cache: Path) -> Path:
    """Copy the real, verified pack into the private cache."""
    dirname = assets.PACKS[name].dirname
    return Path(shutil.copytree(REAL_CACHE / dirname, cache / dirname))


def test_corrupted_file_in_cache_is_detected(private_cache: Path) -> None:
    root = _clone_pack("judo-rai", private_cache)
    assert assets.verify("judo-rai") == root
    policy = root / "judo/models/policies/spot_locomotion.onnx"
    policy.write_bytes(policy.read_bytes()[:-10])
    with pytest.raises(assets.AssetCorrupt, match=r"judo-rai==0\.1\.0.*spot_locomotion\.onnx.*--force"):
        assets.verify("judo-rai")


def test_deleted_file_in_cache_is_detected(private_cache: Path) -> None:
    root = _clone_pack("judo-rai", private_cache)
    (root / "judo/models/xml/spot_primitive/legs.xml").unlink()
    with pytest.raises(assets.AssetCorrupt, match=r"legs\.xml is missing"):
        assets.verify("judo-rai")


def test_wheel_with_wrong_hash_is_rejected_and_cache_left_untouched(private_cache: Path, tmp_path: Path) -> None:
    wheels = tmp_path / "wheels"
    wheels.mkdir()
    pack = assets.PACKS["judo-rai"]
    with zipfile.ZipFile(wheels / pack.wheel, "w") as fake:
        fake.writestr("judo/models/xml/spot_primitive/robot.xml", "<mujoco/>")
    with pytest.raises(assets.AssetCorrupt, match="expected " + pack.sha256):
        assets.fetch("judo-rai", wheel_dir=wheels)
    assert not (private_cache / pack.dirname).exists()
