"""service.sto: the Storage files hns writes, read back by OpenSim itself and by numpy."""

from __future__ import annotations

import numpy as np
import opensim
import pytest

from service.encoders.sto import to_sto

opensim.Logger.removeFileSink()  # OpenSim would otherwise write opensim.log into the working directory


def columns(n: int = 200, *, nan: bool = False) -> list[tuple[str, np.ndarray]]:
    rng = np.random.default_rng(7)
    t = np.arange(n) / 100.0 + 0.25
    cols = [("time", t), ("theta1", np.sin(t)), ("tau2_Nm", rng.normal(scale=30.0, size=n)),
            ("tiny", rng.normal(size=n) * 1e-300), ("huge", rng.normal(size=n) * 1e250),
            ("neg_zero", np.full(n, -0.0)), ("third", t / 3.0)]
    if nan:
        cols[2][1][[0, 17, n - 1]] = np.nan
    return cols


HEADER = ["hns 0.1: inverse dynamics of walk=1.c3d", "2024-05-01 12 34", "endheader is a word here", "",
          "line\nbreak"]


def write(tmp_path, cols, **kw) -> str:
    path = tmp_path / "out.sto"
    path.write_bytes(to_sto(cols, name="hns_inverse_dynamics", **kw))
    return str(path)


def assert_same(got: np.ndarray, want: np.ndarray) -> None:
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=0)
    np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
    np.testing.assert_array_equal(np.signbit(got[~np.isnan(got)]), np.signbit(want[~np.isnan(want)]))


@pytest.mark.parametrize("nan", [False, True], ids=["finite", "with-nan"])
def test_opensim_timeseriestable_reads_every_column(tmp_path, nan: bool) -> None:
    cols = columns(nan=nan)
    table = opensim.TimeSeriesTable(write(tmp_path, cols, header_lines=HEADER))
    assert table.getNumRows() == len(cols[0][1])
    assert list(table.getColumnLabels()) == [label for label, _ in cols[1:]]
    assert_same(np.array(table.getIndependentColumn()), cols[0][1])
    for label, values in cols[1:]:
        assert_same(table.getDependentColumn(label).to_numpy(), values)
    assert table.getTableMetaDataAsString("inDegrees") == "no"
    assert table.getTableMetaDataAsString("nRows") == str(len(cols[0][1]))
    header = table.getTableMetaDataAsString("header").splitlines()
    assert header[0] == "hns_inverse_dynamics"
    assert header[1:] == ["# hns 0.1: inverse dynamics of walk:1.c3d", "# 2024-05-01 12 34",
                          "# end header is a word here", "# line break"]


def test_opensim_storage_reads_finite_files(tmp_path) -> None:
    cols = columns()
    st = opensim.Storage(write(tmp_path, cols, header_lines=HEADER))
    assert st.getSize() == len(cols[0][1]) and not st.isInDegrees()
    labels = st.getColumnLabels()
    assert [labels.get(k) for k in range(labels.getSize())] == [label for label, _ in cols]
    for r in (0, 99, len(cols[0][1]) - 1):
        row = st.getStateVector(r)
        assert row.getTime() == cols[0][1][r]
        assert [row.getData().get(k) for k in range(len(cols) - 1)] == [float(v[r]) for _, v in cols[1:]]


def test_numpy_reads_it_back() -> None:
    cols = columns(nan=True)
    text = to_sto(cols, name="hns", header_lines=HEADER).decode()
    head, _, body = text.partition("endheader\n")
    assert head.splitlines()[:5] == ["hns", "version=1", "nRows=200", f"nColumns={len(cols)}", "inDegrees=no"]
    assert body.splitlines()[0].split("\t") == [label for label, _ in cols]
    data = np.loadtxt(body.splitlines()[1:], delimiter="\t")
    for k, (_, values) in enumerate(cols):
        np.testing.assert_array_equal(data[:, k], values)   # shortest round-trip: exactly the same doubles
    assert "\tNaN\t" in body


@pytest.mark.parametrize(
    ("cols", "kw"),
    [([("t", np.arange(2.0))], {}),
     ([("time", np.array([0.0, 0.0]))], {}),
     ([("time", np.arange(2.0)), ("a b", np.arange(2.0))], {}),
     ([("time", np.arange(2.0)), ("a", np.arange(3.0))], {}),
     ([("time", np.arange(2.0)), ("a", np.array([1.0, np.inf]))], {}),
     ([("time", np.arange(2.0)), ("a", np.arange(2.0)), ("a", np.arange(2.0))], {}),
     ([("time", np.arange(2.0))], {"name": "nRows=3"}),
     ([("time", np.arange(2.0))], {"name": "2024 05"}),
     ([("time", np.arange(2.0))], {"name": "version 2"})],
    ids=["no-time", "time-repeats", "space-in-label", "lengths", "infinity", "repeated-label", "name-equals",
         "name-numbers", "name-key"],
)
def test_refuses_what_opensim_would_misread(cols, kw) -> None:
    with pytest.raises(ValueError):
        to_sto(cols, **{"name": "hns", **kw})
