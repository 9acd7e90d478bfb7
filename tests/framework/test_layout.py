"""A flat vector's declared layout (grinding.framework.layout): indices generated from it."""

import pytest

from grinding.framework.layout import BOOL, Field, Layout


def test_indices_sizes_and_pairs_come_from_the_declaration():
    layout = Layout((("mode", 1), ("q", 7), ("flag", 1, BOOL), ("F_hist", 3)))
    i = layout.indices
    assert (i.mode, i.q, i.flag, i.F_hist) == (0, slice(1, 8), 8, slice(9, 12))
    assert layout.size == 12 and len(layout) == 4
    assert layout.pairs == (("mode", 1), ("q", 7), ("flag", 1), ("F_hist", 3))
    assert layout.names == ("mode", "q", "flag", "F_hist")
    assert layout.slice("mode") == slice(0, 1) and layout.slice("q") == slice(1, 8)
    assert list(layout)[2] == Field("flag", 1, BOOL)
    x = list(range(12))
    assert x[i.q] == [1, 2, 3, 4, 5, 6, 7] and x[i.flag] == 8


def test_read_and_with_round_trip_and_bools_read_as_bools():
    layout = Layout((("mode", 1), ("q", 2), ("flag", 1, BOOL)))
    x = layout.With(layout.Zeros(), mode=3, q=[0.5, -1.0], flag=True)
    assert x == [3.0, 0.5, -1.0, 1.0]
    fields = layout.Read(x)
    assert fields == {"mode": 3.0, "q": [0.5, -1.0], "flag": True}
    assert fields["flag"] is True and layout.Read(layout.Zeros())["flag"] is False
    assert layout.With(layout.Zeros(), **fields) == x
    with pytest.raises(ValueError, match="takes 2 values"):
        layout.With(x, q=[1.0])
    with pytest.raises(ValueError, match="3 values, expected 4"):
        layout.Read([0.0] * 3)
    with pytest.raises(KeyError, match="no field 'v'"):
        layout.index("v")


def test_concatenation_and_selection_keep_the_order():
    a, b = Layout((("x", 2),)), Layout((("y", 1), ("z", 3)))
    joined = a + b
    assert joined.pairs == (("x", 2), ("y", 1), ("z", 3)) and joined.indices.z == slice(3, 6)
    assert joined.Take("z", "x").pairs == (("z", 3), ("x", 2))


@pytest.mark.parametrize("fields, message", [
    ((("a", 1), ("a", 2)), "declared twice"),
    ((("a", 0),), "size 0"),
    ((("a", 1.5),), "size 1.5"),
    ((("a", 2, BOOL),), "bool field 'a' has size 2"),
    ((("a", 1, "int"),), "kind 'int'"),
])
def test_bad_declarations_are_refused(fields, message):
    with pytest.raises(ValueError, match=message):
        Layout(fields)
