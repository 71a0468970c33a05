"""The HMI's one strict parser (`hmi.inputs`): what was typed is what is checked."""

from __future__ import annotations

import math

import numpy as np
import pytest

from engine.errors import InputError
from engine.session.session import JOG_STEP_MAX_MM
from hmi import inputs
from hmi.inputs import ControlForm, Spec, format_value, parse, settings_from_form


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("1", 1.0),
        ("0.25", 0.25),
        (".5", 0.5),
        ("5.", 5.0),
        ("2.5e1", 25.0),
        ("1E1", 10.0),
        ("+3", 3.0),
        (" 4 ", 4.0),  # spaces around the number are no part of it
        ("50", 50.0),  # the range's end is allowed
    ],
)
def test_a_number_is_read_exactly(text: str, value: float) -> None:
    """Numbers in decimal or exponent notation are read as Python reads them."""
    assert parse(inputs.STEP_MM, text) == value


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("1e9", "1e+09 is out of range"),  # 10⁹ mm, not the 19 a number widget makes of it
        ("", "empty"),
        ("   ", "empty"),
        ("abc", "'abc' is not a number"),
        ("NaN", "'NaN' is not a number"),
        ("inf", "'inf' is not a number"),
        ("1e999", "1e999 is beyond any range"),  # float() would make it inf
        ("-1", "-1 is out of range"),
        ("0", "0 is out of range"),  # a step is more than 0
        ("1_0", "'1_0' is not a number"),  # float() reads 10
        ("0x10", "'0x10' is not a number"),
        ("١٠", "is not a number"),  # Arabic-Indic digits: float() reads 10
        ("1 2", "'1 2' is not a number"),
        ("19abc", "'19abc' is not a number"),
    ],
)
def test_anything_else_is_refused_naming_field_text_and_range(text: str, reason: str) -> None:
    """A refusal names the field, what was typed, why, and what is allowed (the engine's
    jog limit)."""
    with pytest.raises(InputError) as e:
        parse(inputs.STEP_MM, text)
    message = str(e.value)
    assert message.startswith(f"Step [mm]: {text!r} refused: ")
    assert reason in message
    assert message.endswith(f"allowed a number > 0 and <= {JOG_STEP_MAX_MM:g} mm")


def test_whole_number_fields_refuse_fractions() -> None:
    """A whole-number field takes 10, 1e1 and 10.0 as 10 and refuses 2.5 (never truncated);
    the value is an int, exact for digits."""
    spec = Spec("Count", 1, 2**31 - 1, whole=True)
    assert parse(spec, "10") == 10 and isinstance(parse(spec, "10"), int)
    assert parse(spec, "1e1") == 10 and parse(spec, "10.0") == 10
    assert parse(spec, "2147483647") == 2**31 - 1
    for text in ("2.5", "1e-1", "0.999999"):
        with pytest.raises(InputError, match="is not a whole number; allowed a whole number"):
            parse(spec, text)
    with pytest.raises(InputError, match="out of range"):
        parse(spec, "1e20")  # the holder's Seed that once overflowed viser


def test_non_text_is_refused() -> None:
    """What a field holds is text; a number or a list sent in its place is refused."""
    for value in (1e30, 5, None, [1, 2], True):
        with pytest.raises(InputError, match="is not text"):
            parse(inputs.SEED, value)
    with pytest.raises(InputError, match="longer than"):
        parse(inputs.SEED, "1" * (inputs.TEXT_MAX + 1))


def test_per_axis_and_vector_fields() -> None:
    """One gain for all six axes, or six; a vector field takes exactly its count; each value
    is checked against the range (Kp's from the engine)."""
    assert parse(inputs.KP, "0.8") == (0.8,) * 6
    assert parse(inputs.KP, "0.1, 0.2 0.3;0.4,0.5 , 0.6") == (0.1, 0.2, 0.3, 0.4, 0.5, 0.6)
    assert parse(inputs.MOVE_MM, "1, -2, 3") == (1.0, -2.0, 3.0)
    for spec, text, reason in (
        (inputs.KP, "0.8, 0.8", "2 values"),
        (inputs.KP, "0.8,,0.8,0.8,0.8,0.8", "'' is not a number"),
        (inputs.KP, "nan", "'nan' is not a number"),
        (inputs.KP, "2, 0, 0, 0, 0, 0", "2 is out of range"),
        (inputs.MOVE_MM, "1, 2", "2 values"),
        (inputs.MOVE_MM, "0, 0, 301", "301 is out of range"),
    ):
        with pytest.raises(InputError, match=reason):
            parse(spec, text)


def test_what_a_field_shows_reads_back_as_its_value() -> None:
    """The text of a value in force parses back to it (per-axis values typed once when
    equal)."""
    for spec, value in (
        (inputs.KP, (0.6,) * 6),
        (inputs.KI, (0.0, 0.5, 1.0, 1.5, 2.0, 2.5)),
        (inputs.SEED, 12345),
        (inputs.TOLERANCE_MM, 0.05),
        (inputs.START_ERROR, (10.5, 17.5, -5.5, -0.9, -0.6, -2.0)),
        (inputs.START_ERROR, (1.0,) * 6),  # not per axis: all six shown
    ):
        text = format_value(value, per_axis=spec.per_axis)
        assert parse(spec, text) == value, text
    assert format_value((0.6,) * 6, per_axis=True) == "0.6"


def test_the_control_form_maps_onto_the_settings() -> None:
    """Parsed values reach the settings in SI; the engine checks what the form does not
    bound (a tolerance beyond its range)."""
    from engine.dpc.settings import DpcSettings

    base = DpcSettings()
    form = ControlForm(
        "Without DPM (PR)", "block_rms", 10, (1.0,) * 6, (0.0,) * 6, (0.0,) * 6, 0.03, 0.02
    )
    s = settings_from_form(form, base)
    assert s.mode == "pr" and s.tolerance_pos == pytest.approx(0.03e-3)
    assert s.tolerance_rot == pytest.approx(math.radians(0.02))
    np.testing.assert_array_equal(s.gains.arrays()[0], np.ones(6))
    with pytest.raises(InputError, match="tolerance_pos"):
        settings_from_form(
            ControlForm("With DPM", "block_rms", 10, *([(0.5,) * 6] * 3), 50.0, 0.05), base
        )
