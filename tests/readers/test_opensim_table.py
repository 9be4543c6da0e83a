"""OpenSim .mot/.sto reader: both header styles, the angle unit, and the faults."""

from __future__ import annotations

import types

import numpy as np
import pytest

from hns_core.errors import ReaderError, UnsupportedFormatError
from hns_core.mapping import select_angles
from hns_core.readers import opensim_table as ost
from tests import mocap_fixtures as fx


def probe(data: bytes, name: str = "ik.mot") -> types.SimpleNamespace:
    return types.SimpleNamespace(data=data, head=data[:65536], filename=name)


def test_generated_mot_in_degrees() -> None:
    mov = fx.movement()
    r = ost.read(probe(fx.mot_bytes(mov)))
    assert r.format == "opensim-storage" and r.version == "Storage version 1"
    assert [(a.name, a.column, a.unit) for a in r.angles] == [("trunk", 2, "deg"), ("neck", 3, "deg"),
                                                               ("head", 4, "deg")]
    np.testing.assert_array_equal(r.time, mov.time)
    got = np.radians(np.column_stack([a.values for a in r.angles]))
    np.testing.assert_allclose(got, mov.theta, rtol=0, atol=1e-12)
    assert any("inDegrees=yes" in n for n in r.notes)


def test_mapped_by_the_columns_option() -> None:
    """The existing mapping takes the channels as they are (this test follows hns_core.mapping' API)."""
    mov = fx.movement()
    r = ost.read(probe(fx.mot_bytes(mov, names=("lumbar", "cervical", "skull"))))
    sel = select_angles(r, columns={"theta1": "lumbar", "theta2": "cervical", "theta3": 4}, convention="absolute")
    np.testing.assert_allclose(sel.theta, mov.theta, rtol=0, atol=1e-12)
    assert sel.source["columns"]["theta1"]["unit_from"] == "file"


OLD_MOT = (b"\n# SIMM Motion File Header:\nname subject01_ik\ndatacolumns 4\ndatarows 2\nrange 0 0.01\nendheader\n"
           b"              time     pelvis_tilt       pelvis_tx      hip_flexion_r\n"
           b"        0.00000000     -3.1            0.5        20.0\n"
           b"        0.01000000     -3.2            0.6        21.0\n")


def test_old_header_states_no_unit() -> None:
    r = ost.read(probe(OLD_MOT))
    assert r.version == "SIMM / OpenSim 3 .mot header" and r.separator == " "
    assert [a.unit for a in r.angles] == [None, None, None] and r.extra["name"] == "subject01_ik"
    assert any("not stated by the file" in n for n in r.notes)
    np.testing.assert_allclose(r.angles[2].values, [20.0, 21.0])


def test_radians_translations_and_comments() -> None:
    data = (b"states\nversion=1\nnRows=2\nnColumns=4\ninDegrees=no\nThis file contains free text.\n\nendheader\n"
            b"time\tknee\tpelvis_tx\thead\n0\t0.1\t1.5\t\n0.01\t0.2\t1.6\t0.3\n")
    r = ost.read(probe(data, "states.sto"))
    assert [(a.name, a.unit) for a in r.angles] == [("knee", "rad"), ("pelvis_tx", None), ("head", "rad")]
    assert np.isnan(r.angles[2].values[0])
    assert any("translational" in n for n in r.notes) and any("empty cell" in n for n in r.notes)


def test_angles_are_in_degrees_sentence() -> None:
    data = b"Coordinates\nversion=1\nAngles are in degrees.\nendheader\ntime\ta\n0\t1\n"
    assert ost.read(probe(data)).angles[0].unit == "deg"


@pytest.mark.parametrize(
    ("data", "line", "message"),
    [(b"ik\nversion=1\nnRows=1\nnColumns=2\ninDegrees=yes\ntime\ta\n0\t1\n", 6, "no 'endheader' line came before"),
     (b"ik\nversion=1\nnRows=1\n", 3, "no 'endheader' line in the file's 3 line"),
     (b"ik\nendheader\nt\ta\n0\t1\n", 3, "not 'time'"),
     (b"ik\nendheader\ntime\ta\n0\t1\t2\n", 4, "3 cells; the header names 2"),
     (b"ik\nendheader\ntime\ta\n0\tone\n", 4, "expected a number, found 'one'"),
     (b"ik\ninDegrees=maybe\nendheader\ntime\ta\n0\t1\n", 2, "inDegrees is 'maybe'")],
    ids=["endheader-missing", "header-only", "no-time", "row-width", "not-a-number", "inDegrees"],
)
def test_faults_name_the_line(data: bytes, line: int, message: str) -> None:
    with pytest.raises(ReaderError, match=message) as e:
        ost.read(probe(data))
    assert e.value.fault.line == line and e.value.fault.file == "ik.mot"


def test_vector_tables_are_refused() -> None:
    with pytest.raises(UnsupportedFormatError, match="Vec3"):
        ost.read(probe(b"DataType=Vec3\nversion=2\nendheader\ntime\tm\n0\t1,2,3\n", "markers.sto"))


def test_sniff() -> None:
    assert ost.sniff(probe(fx.mot_bytes(), "x.txt"))
    assert ost.sniff(probe(OLD_MOT))
    assert ost.sniff(probe(b"ik\nversion=1\nnRows=1\n"))        # so that the missing endheader is reported
    assert not ost.sniff(probe(b"time,theta1\n0,1\n", "x.mot"))
    assert not ost.sniff(probe(b"PathFileType\t4\n"))
