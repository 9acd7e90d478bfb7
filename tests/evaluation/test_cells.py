"""grinding.evaluation.cells: how the studies' tables show a value."""

import math

import numpy as np
import pytest

from grinding.evaluation.cells import Cell


@pytest.mark.parametrize("value, digits, text", [
    (1.25, 1, "1.2"), (1.26, 1, "1.3"), (3, 0, "3"), (np.float64(2.5), 2, "2.50"),
    (math.nan, 1, "—"), (math.inf, 1, "—"), (None, 1, "—"), ("", 1, "—"),
    (True, 1, "yes"), (False, 1, "no"), ("hold", 1, "hold"), ("2.5", 1, "2.5")])
def test_a_cell_is_the_value_to_its_digits_or_a_dash_or_yes_no(value, digits, text):
    assert Cell(value, digits) == text
