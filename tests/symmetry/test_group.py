import itertools

import numpy as np
import pytest

from skoop.symmetry import C2, K4, ReflectionGroup, SymmetryError


@pytest.mark.parametrize("group", [C2, K4, ReflectionGroup(("a", "b", "c"))])
def test_group_axioms_and_character_orthogonality(group):
    elems = list(group.elements)
    assert len(elems) == group.order == 2 ** len(group.generators)
    for a, b, c in itertools.product(elems, repeat=3):
        assert group.multiply(group.multiply(a, b), c) == group.multiply(a, group.multiply(b, c))
    for a in elems:
        assert group.multiply(a, 0) == a and group.multiply(a, a) == 0
    table = np.array(group.character_table)
    np.testing.assert_array_equal(table @ table.T, group.order * np.eye(group.order))
    for s in group.irreps:  # characters are homomorphisms
        for a, b in itertools.product(elems, repeat=2):
            assert group.character(s, group.multiply(a, b)) == group.character(s, a) * group.character(s, b)


def test_names():
    assert (C2.name, K4.name) == ("C2", "K4")
    assert K4.element("sagittal", "transversal") == 3
    assert K4.generator_names(2) == ("transversal",)
    assert K4.irrep_name(0) == "trivial" and K4.irrep_name(1) == "sign(sagittal)"


@pytest.mark.parametrize(
    "make",
    [
        lambda: ReflectionGroup(()),
        lambda: ReflectionGroup(("a", "a")),
        lambda: C2.element("transversal"),
        lambda: C2.multiply(0, 2),
        lambda: C2.character(0, -1),
    ],
)
def test_bad_input_raises(make):
    with pytest.raises(SymmetryError):
        make()
