import numpy as np
import pytest

from codec.cuer import c3d_io
from codec.errors import InputError


def test_c3d_round_trip_keeps_names_rate_and_missing_markers(tmp_path):
    rng = np.random.default_rng(0)
    m = rng.normal(0, 100, (40, 5, 3)).astype(np.float32)
    m[3, 2] = np.nan
    m[10:15, 4] = np.nan
    labels = ["hand:a", "hand:b", "face:c", "face:d", "face:e"]
    c3d_io.write(tmp_path / "x.c3d", m, labels, 120)
    got, lab, rate = c3d_io.read(tmp_path / "x.c3d")
    assert lab == tuple(labels) and rate == 120
    np.testing.assert_array_equal(np.isnan(got), np.isnan(m))
    np.testing.assert_allclose(got[np.isfinite(m)], m[np.isfinite(m)], atol=1e-3)


def test_a_name_map_renames_and_select_orders_markers(tmp_path):
    m = np.arange(2 * 2 * 3, dtype=np.float32).reshape(2, 2, 3)
    c3d_io.write(tmp_path / "y.c3d", m, ["RIDX3", "LFHD"], 120)
    (tmp_path / "map.tsv").write_text("RIDX3\thand:index_tip\nLFHD\tface:forehead_l2\n")
    got, lab, _ = c3d_io.read(tmp_path / "y.c3d", tmp_path / "map.tsv")
    assert lab == ("hand:index_tip", "face:forehead_l2")
    sel = c3d_io.select(got, lab, ["face:forehead_l2", "hand:nothing", "hand:index_tip"])
    np.testing.assert_allclose(sel[:, 0], m[:, 1])
    assert np.isnan(sel[:, 1]).all()


def test_reading_garbage_is_an_input_error(tmp_path):
    (tmp_path / "bad.c3d").write_bytes(b"not a c3d file at all" * 30)
    with pytest.raises(InputError):
        c3d_io.read(tmp_path / "bad.c3d")
    with pytest.raises(InputError):
        c3d_io.read(tmp_path / "missing.c3d")
