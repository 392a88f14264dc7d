"""Archived datasets (tests/data, see its README): recomputed and compared with `compare`'s logic."""
import pathlib

import numpy as np
import pytest

from nonschw_ti.scan import metadata
from nonschw_ti.products.compare import compare_datasets
from nonschw_ti.scan import read_dataset
from nonschw_ti.scan import run_scan, spec_from_meta

DATA = pathlib.Path(__file__).resolve().parents[1] / "data"
ARCHIVED = sorted(DATA.glob("*.mcap"))


def _same_environment(meta) -> bool:
    now = metadata.versions()
    same = all(meta[k] == now[k] for k in ("taichi_version", "numpy_version", "python_version"))
    return same and meta["platform"].split()[:2] == now["platform"].split()[:2]


def test_archive_is_present():
    assert {p.stem for p in ARCHIVED} == {"fig06a", "fig01c", "map_Q_k0"}


@pytest.mark.parametrize("path", ARCHIVED, ids=[p.stem for p in ARCHIVED])
def test_recomputed_dataset_matches_the_archive(path, tmp_path):
    stored = read_dataset(path, tolerate_truncation=False)
    assert stored.complete
    before = path.read_bytes()
    spec = spec_from_meta(stored.meta)
    assert spec.digest() == stored.meta["spec_digest"]
    fresh = read_dataset(run_scan(spec, tmp_path, tile_size=int(stored.meta["tile_size"]), show_progress=False).mcap)
    assert path.read_bytes() == before  # the archive is never rewritten
    if _same_environment(stored.meta):
        c = compare_datasets(stored, fresh, rtol=0.0)
        assert c.identical and fresh.digest == stored.digest, c.rows
        return
    # another platform or version: the stated tolerance (tests/data/README.md)
    np.testing.assert_array_equal(fresh.status, stored.status)
    if stored.kind == "fli":
        far = np.abs(stored.fli - stored.threshold) > 1.0
        np.testing.assert_array_equal(fresh.classification()[far], stored.classification()[far])
        regular = stored.fli < stored.threshold - 1.0
        assert np.all(np.abs(fresh.fli[regular] - stored.fli[regular]) <= 0.1)
    if stored.kind == "section":
        for o, pts in stored.sections.items():
            if stored.arrays["status"][o] == 0 and o == 0:  # r0 = 15, the regular orbit
                np.testing.assert_allclose(fresh.sections[o]["r"][:20], pts["r"][:20], rtol=1e-6)


def test_a_changed_result_is_caught(tmp_path):
    # the comparison is not blind: perturbing one stored value makes it fail
    stored = read_dataset(DATA / "fig06a.mcap")
    other = read_dataset(DATA / "fig06a.mcap")
    other.arrays["fli"] = other.fli.copy()
    other.arrays["fli"][3] += 1e-9
    assert not compare_datasets(stored, other, rtol=0.0).within_tolerance
    assert compare_datasets(stored, other, rtol=1e-6).within_tolerance
