import pytest

from navtool.errors import InputError
from navtool.io.tablespec import load_tablespec

GOOD = """
format = "navtool.tablespec/1"
[model]
name = "single-integrator"
dim = 2
[domain]
shape = "superellipse"
semi_axes = [2.0, 1.0]
exponent = 4.0
[goal]
center = [1.0, 0.0]
radius = 0.2
[grid]
cells = 64
"""


def test_good_spec_is_made_canonical(tmp_path):
    p = tmp_path / "leg.toml"
    p.write_text(GOOD)
    spec = load_tablespec(p)
    assert spec.leg.semi_axes == (1.0, 0.5)
    assert spec.leg.goal_center == (0.5, 0.0) and spec.leg.goal_radius == 0.1
    assert spec.cells == 64 and spec.id == "leg"


def test_car_kappa_rescales_with_the_leg_axis(tmp_path):
    p = tmp_path / "car.toml"
    p.write_text(GOOD.replace('name = "single-integrator"', 'name = "dubins"\nkappa = 1.0'))
    spec = load_tablespec(p)
    # lengths measured in units of a₀ = 2: κ = v/(σ² ℓ) halves
    assert spec.leg.kappa == pytest.approx(0.5)
    assert spec.heading_cells == 32


@pytest.mark.parametrize(
    "old, new, field",
    [
        ('format = "navtool.tablespec/1"', 'format = "x"', "format"),
        ("dim = 2", "dim = 4", "model.dim"),
        ("exponent = 4.0", "exponent = 1.5", "domain.exponent"),
        ("radius = 0.2", "radius = -0.2", "goal.radius"),
        ("cells = 64", "cells = 3", "grid.cells"),
        ("cells = 64", "cells = 64\nfoo = 1", "grid.foo"),
        ("center = [1.0, 0.0]", "center = [1.0]", "goal.center"),
        ("center = [1.0, 0.0]", "center = [5.0, 0.0]", "goal"),
        ("semi_axes = [2.0, 1.0]", "semi_axes = [1.0, 2.0]", "domain.semi_axes"),
    ],
)
def test_bad_specs_name_the_field(tmp_path, old, new, field):
    p = tmp_path / "bad.toml"
    p.write_text(GOOD.replace(old, new))
    with pytest.raises(InputError) as info:
        load_tablespec(p)
    assert f"bad.toml: {field}" in str(info.value)


def test_malformed_toml_names_the_line(tmp_path):
    p = tmp_path / "broken.toml"
    p.write_text("format = \n")
    with pytest.raises(InputError, match=r"broken.toml: malformed TOML.*line 1"):
        load_tablespec(p)
