"""One angle_unit for arrays and files, the path entry point, and the options' own refusals: what a script
calling the core gets (the service's answers to the same requests are in tests/service)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from hns_core import AnalysisOptions, Mapping, ProcessingSpec, analyse, analyse_file, analyse_path
from hns_core.errors import InputError, MappingError
from hns_core.fields import is_default

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
COLUMNS = {"theta1": "Trunk", "theta2": "Neck", "theta3": "Head"}


def test_one_angle_unit_reads_a_file_as_it_reads_arrays() -> None:
    """angle_unit="deg" is the unit of a file's unitless columns, exactly as it is the unit of arrays: the file
    read with it gives the forces of its own columns posted as degrees."""
    path = EXAMPLES / "trial_angles.csv"
    from_file = analyse_path(path, AnalysisOptions.create(angle_unit="deg", mapping={"columns": COLUMNS}))
    assert from_file.input.angle_unit == "deg" and from_file.input.angle_unit_from == "given"
    assert from_file.input.source["columns"]["theta1"]["unit_from"] == "user"
    rows = np.loadtxt(path, delimiter=",", skiprows=1, converters=lambda s: float(s.strip('"')), encoding="utf-8")
    from_arrays = analyse(rows[:, 0] / 1000.0, rows[:, 1:], AnalysisOptions.create(angle_unit="deg"))
    np.testing.assert_array_equal(from_file.dynamics.F, from_arrays.dynamics.F)
    # without it, the file's columns are refused (a unit is never guessed); arrays default to degrees
    with pytest.raises(MappingError, match="the angle unit must be stated") as e:
        analyse_path(path, AnalysisOptions.create(mapping={"columns": COLUMNS}))
    assert e.value.faults[0].path == ("angle_unit",)
    defaulted = analyse(rows[:, 0] / 1000.0, rows[:, 1:])
    assert AnalysisOptions().angle_unit is None and is_default(AnalysisOptions().array_unit)
    assert (defaulted.input.angle_unit, defaulted.input.angle_unit_from) == ("deg", "default")
    np.testing.assert_array_equal(defaulted.dynamics.F, from_arrays.dynamics.F)


def test_angle_unit_in_the_mapping_is_refused_naming_the_one_option() -> None:
    with pytest.raises(InputError, match="one option for arrays and files alike") as e:
        AnalysisOptions.create(mapping={"angle_unit": "deg", "columns": COLUMNS})
    assert e.value.faults[0].path == ("mapping", "angle_unit")
    with pytest.raises(TypeError):
        Mapping(angle_unit="deg")  # type: ignore[call-arg]
    with pytest.raises(InputError, match="angle_unit"):
        AnalysisOptions.create(angle_unit="grad")


def test_analyse_path_is_analyse_file_of_the_bytes_and_closes_the_file() -> None:
    """(The suite turns every warning into an error: a file left open would be a ResourceWarning.)"""
    path = EXAMPLES / "trial_points.csv"
    options = AnalysisOptions.create(mapping={"facing": "right", "length_unit": "cm"})
    by_path = analyse_path(str(path), options)
    by_bytes = analyse_file(path.read_bytes(), path.name, options)
    np.testing.assert_array_equal(by_path.dynamics.F, by_bytes.dynamics.F)
    assert by_path.input.source == by_bytes.input.source and by_path.notes == by_bytes.notes
    assert by_path.timings["read"] > 0
    with pytest.raises(FileNotFoundError):
        analyse_path(EXAMPLES / "no such file.csv")


@pytest.mark.parametrize("axis", [42, [1.0, 0.0], [0.0, float("nan"), 1.0], [0, 0, 0], "+w", "forward"])
def test_an_axis_that_is_no_axis_is_refused_when_the_mapping_is_made(axis) -> None:
    for name in ("forward", "up"):
        with pytest.raises(MappingError, match=rf"^mapping\.{name}: (an axis|.* is not an axis|the zero vector)") as e:
            Mapping(**{name: axis})
        assert e.value.faults[0].path == ("mapping", name)
    with pytest.raises(InputError) as e:
        AnalysisOptions.create(mapping={"forward": axis, "up": axis})
    assert {f.path for f in e.value.faults} == {("mapping", "forward"), ("mapping", "up")}


def test_axes_that_are_axes_are_kept_as_given() -> None:
    for axis in ("auto", " +X ", "-z", [0.0, 1.0, 0.0], (1, 1, 0)):
        assert Mapping(forward=axis, up=axis if axis != "auto" else None).forward == axis


def test_forward_for_an_angle_file_is_said_to_be_unused() -> None:
    options = AnalysisOptions.create(angle_unit="deg", mapping={"columns": COLUMNS, "forward": "+x"})
    analysis = analyse_path(EXAMPLES / "trial_angles.csv", options)
    assert any(n.startswith("forward given but not used: it is for 3-D marker files") for n in analysis.notes)
    both = dataclasses.replace(options, mapping=Mapping(columns=COLUMNS, forward="+x", up="+z"))
    assert any(n.startswith("forward and up given but not used: they are")
               for n in analyse_path(EXAMPLES / "trial_angles.csv", both).notes)


def test_processing_spec_is_keyword_only() -> None:
    with pytest.raises(TypeError):
        ProcessingSpec("auto")  # type: ignore[misc]
    assert ProcessingSpec(filter="butterworth").filter == "butterworth"


def test_an_unknown_option_alone_is_an_input_error() -> None:
    with pytest.raises(InputError, match="unknown option 'bogus'") as e:
        AnalysisOptions.create(bogus=1)
    assert e.value.faults[0].path == ("bogus",)


def test_theta_sd_of_a_file_is_in_the_unit_its_columns_state() -> None:
    """A .mot in degrees, angle_unit not given: theta_sd is read in the file's degrees, so the band equals the
    band of the same file with angle_unit="deg" given, and is not the band of theta_sd taken as radians."""
    path = EXAMPLES / "trial.mot"
    mapping = {"columns": {"theta1": "trunk", "theta2": "neck", "theta3": "head"}}
    stated = analyse_path(path, AnalysisOptions.create(mapping=mapping, theta_sd=[0.5, 0.5, 0.5]))
    given = analyse_path(path, AnalysisOptions.create(mapping=mapping, angle_unit="deg", theta_sd=[0.5, 0.5, 0.5]))
    assert stated.input.angle_unit == "deg"
    np.testing.assert_array_equal(stated.uncertainty.parts["noise"]["F"], given.uncertainty.parts["noise"]["F"])
    as_rad = analyse_path(path, AnalysisOptions.create(mapping=mapping, theta_sd=[0.5 * np.pi / 180] * 3,
                                                       angle_unit="deg"))
    assert not np.allclose(as_rad.uncertainty.parts["noise"]["F"], stated.uncertainty.parts["noise"]["F"])


def test_an_infinite_cell_is_named_in_plain_words() -> None:
    """A file cell of "inf" is refused at its line and column with "is inf", not numpy's repr
    ("np.float64(inf)"), which reached the problem document's errors[].detail."""
    path = EXAMPLES / "trial_angles.csv"
    text = path.read_text().splitlines()
    cells = text[10].split(",")
    text[10] = ",".join([cells[0], '"inf"', *cells[2:]])
    with pytest.raises(InputError) as e:
        analyse_file(("\n".join(text) + "\n").encode(), path.name,
                     AnalysisOptions.create(angle_unit="deg", mapping={"columns": COLUMNS}))
    details = [f.detail for f in e.value.faults]
    assert details == ["theta[9, 0] is inf"], details
    assert e.value.faults[0].path == ("theta", 9, 0)
