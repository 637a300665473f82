"""Every function and class of vmserv._core under random arguments (see binding_properties.py):
a finite result or a ValueError/TypeError, never a crash, a hang or a non-finite value. Each
property runs in a child interpreter with a timeout."""

from __future__ import annotations

import pytest
from binding_properties import PROPERTIES
from isolated import run_ok

from vmserv import _core


@pytest.mark.parametrize("name", sorted(PROPERTIES))
@pytest.mark.slow
def test_property(name):
    out = run_ok(
        f"""
        import binding_properties as b
        b.PROPERTIES[{name!r}][0]()
        print("ok")
        """,
        timeout=300,
    )
    assert out.strip().endswith("ok"), out


def test_every_public_name_of_the_module_has_a_property():
    public = {n for n in dir(_core) if not n.startswith("_")}
    covered = {n for _, names in PROPERTIES.values() for n in names}
    assert public - covered == set(), f"names without a property: {sorted(public - covered)}"
    assert covered - public == set(), (
        f"properties of names that do not exist: {sorted(covered - public)}"
    )
