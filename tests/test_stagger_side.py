"""``[[catenary.spans]]``' ``stagger_side``: a curve's wire registered to one side at every
support instead of the zig-zag, the lateral position worked by hand."""

from __future__ import annotations

import numpy as np
import pytest

from catenary_fe.errors import InputError
from catenary_fe.line import lateral_on_line, line_of
from orchestrator.coupling.setup import lateral_position
from orchestrator.scenario import load_scenario

LINE = """extends = "paper"
name = "stagger_side"
[simulation]
eval_first_span = 2
eval_last_span = 4
[catenary]
n_spans = 5
span_m = 50.0
stagger_m = 0.2
[[catenary.spans]]
count = 2
[[catenary.spans]]
count = 2
stagger_m = 0.1
stagger_side = "{side}"
[[catenary.spans]]
count = 1
"""


def _line(tmp_path, side: str):
    f = tmp_path / f"{side}.toml"
    f.write_text(LINE.format(side=side))
    return load_scenario(f).catenary


def test_one_sided_entry_by_hand(tmp_path):
    """Supports 0..5 at 0, 50, ..., 250 m. The first entry zig-zags (+0.2 at support 0, -0.2
    at 1), the second puts 0.1 m to the left at supports 2 and 3, the last zig-zags again
    from support 4 (even: +0.2) to the line's end (support 5, odd: -0.2)."""
    cat = _line(tmp_path, "left")
    assert not cat.uniform
    line = line_of(cat)
    assert line.stagger_signs().tolist() == [1, -1, 1, 1, 1, -1]
    x = np.array([0.0, 25.0, 50.0, 75.0, 100.0, 125.0, 162.5, 200.0, 225.0, 250.0])
    want = [0.2,  # support 0
            0.0,  # mid-way from +0.2 to -0.2
            -0.2,  # support 1
            0.5 * (-0.2 + 0.1),  # mid-way from -0.2 to +0.1
            0.1,  # support 2
            0.1,  # support 2 to 3 both +0.1
            0.75 * 0.1 + 0.25 * 0.2,  # a quarter of the way from +0.1 (support 3) to +0.2
            0.2,  # support 4
            0.0,  # mid-way from +0.2 to -0.2
            -0.2]  # the line's last support
    assert np.allclose(lateral_on_line(line, x), want, rtol=0, atol=1e-15)
    # the scalar form the master calls each step gives the same
    assert lateral_on_line(line, 125.0) == pytest.approx(0.1, abs=1e-15)


def test_right_side_is_the_mirror(tmp_path):
    left, right = line_of(_line(tmp_path, "left")), line_of(_line(tmp_path, "right"))
    x = np.linspace(100.0, 150.0, 11)  # the one-sided spans only
    assert np.allclose(lateral_on_line(right, x), -lateral_on_line(left, x), rtol=0,
                       atol=1e-15)
    assert np.allclose(lateral_on_line(right, x), -0.1, rtol=0, atol=1e-15)


def test_alternate_is_todays_zigzag_bit_for_bit(tmp_path):
    """The default side: the zig-zag as it was computed before the key (each span from
    +-stagger at its first support to -+stagger at its next, the sign by the span's parity),
    to the bit, and a line without spans' zig-zag on the first span (another formula of the
    same line: to round-off)."""
    cat = _line(tmp_path, "alternate")
    line = line_of(cat)
    assert line.stagger_signs().tolist() == [1, -1, 1, -1, 1, -1]
    x = np.linspace(0.0, 250.0, 1001)
    k = line.span_of(x)
    t = (x - line.support_x_m[k]) / (line.support_x_m[k + 1] - line.support_x_m[k])
    before = np.where(k % 2 == 0, 1.0, -1.0) * (line.stagger_m[k] * (1.0 - t)
                                                 - line.stagger_m[k + 1] * t)
    assert np.array_equal(lateral_on_line(line, x), before)
    plain = load_scenario("builtin:paper").catenary
    x = x[x < 50.0]  # span 1 runs between two supports at the paper's stagger
    assert np.allclose(lateral_on_line(line, x), lateral_position(x, plain.span_m,
                                                                  plain.stagger_m),
                       rtol=0, atol=1e-15)


def test_unknown_side_is_refused_naming_the_key(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text(LINE.format(side="outside"))
    with pytest.raises(InputError, match=r"stagger_side.*outside"):
        load_scenario(f)
