"""Scene definition: units, validation, TOML round trip, catalogue, no JAX on import."""

import math
import subprocess
import sys
import tomllib

import pytest

from rodmodel.scene import (SceneError, builtin_scene, catalogue, load_scene, scene_from_dict,
                            scene_to_dict, scene_to_toml, source_direction, with_updates)
from rodmodel.units import to_si


def test_units_convert_to_si():
    assert to_si("13 mm", "m", "f") == pytest.approx(0.013)
    assert to_si("10 MPa", "Pa", "f") == pytest.approx(1e7)
    assert to_si("60 deg", "rad", "f") == pytest.approx(math.pi / 3)
    assert to_si("1.1 g/cm^3", "kg/m^3", "f") == pytest.approx(1100.0)
    assert to_si(0.5, "", "f") == 0.5


@pytest.mark.parametrize("update, fragment", [
    ({"rod.length": "-1 mm"}, "rod.length: must be greater than 0"),
    ({"rod.diameter": 0}, "rod.diameter: must be greater than 0"),
    ({"rod.length": "3 MPa"}, "rod.length: '3 MPa' has dimensions"),
    ({"rod.lenght": 1}, "no scene field 'lenght'"),
    ({"ground.incline": "90 deg"}, "ground.incline: must be less than 90 deg"),
    ({"ground.incline": "95 deg"}, "ground.incline"),
    ({"rod.youngs_modulus": float("nan")}, "rod.youngs_modulus: value nan is not finite"),
    ({"rod.poisson_ratio": 0.5}, "rod.poisson_ratio: must be less than 0.5"),
    ({"light.amplitude": -1.5}, "stimulus[0].amplitude"),
    ({"light.mask": [0.8, 0.2]}, "stimulus[0].mask"),
    ({"rod_model.n_elements": 2}, "rod_model.n_elements"),
    ({"rod_model.integrator": "euler"}, "rod_model.integrator"),
    ({"rod_model.section_law": "cubic"}, "rod_model.section_law: must be one of"),
    ({"rod_model.section_law": "finite", "rod.response_time": "0.5 s"},
     "rod_model.section_law: 'finite' needs"),
    ({"heat.amplitude": -0.1}, "the scene has no heat source"),
])
def test_bad_input_names_the_field(update, fragment):
    with pytest.raises(SceneError) as err:
        with_updates(builtin_scene("light-angle"), update)
    assert fragment in str(err.value)


def test_unknown_section_and_key_in_file(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('[rod]\nlength = "13 mm"\ncolour = "red"\n')
    with pytest.raises(SceneError, match=r"rod: unknown key\(s\) \['colour'\]"):
        load_scene(f)
    f.write_text('[rods]\nlength = "13 mm"\n')
    with pytest.raises(SceneError, match=r"scene: unknown key\(s\) \['rods'\]"):
        load_scene(f)


def test_toml_round_trip_every_builtin_scene():
    names = catalogue()
    assert {"phototropic-flat", "phototropic-incline", "steering", "heat-push",
            "backward-rolling", "light-angle", "thermal-curvature", "nylon"} <= set(names)
    for name in names:
        s = builtin_scene(name)
        again = scene_from_dict(tomllib.loads(scene_to_toml(s)))
        d1, d2 = scene_to_dict(s, units=False), scene_to_dict(again, units=False)
        assert d1.keys() == d2.keys()
        assert s.rod == again.rod and s.ground == again.ground
        for a, b in zip(s.stimulus, again.stimulus):
            assert a.kind == b.kind and a.mask == b.mask
            assert a.elevation == pytest.approx(b.elevation, rel=1e-10)
            assert a.amplitude == b.amplitude


def test_with_updates_aliases():
    s = with_updates(builtin_scene("light-angle"), {"light.angle": "30 deg", "rod.length": "8 mm"})
    assert s.stimulus[0].elevation == pytest.approx(math.pi / 6)
    assert s.rod.length == pytest.approx(8e-3)


def test_an_integer_field_takes_a_numpy_integer_and_refuses_a_fraction():
    """A count computed with numpy (e.g. a mesh's layers - 1) is an integer."""
    import numpy as np

    s = with_updates(builtin_scene("light-angle"), {"rod_model.n_elements": np.int32(58)})
    assert s.rod_model.n_elements == 58 and type(s.rod_model.n_elements) is int
    with pytest.raises(SceneError, match="rod_model.n_elements"):
        with_updates(s, {"rod_model.n_elements": 12.5})


def test_source_direction_conventions():
    s = builtin_scene("phototropic-incline")
    light = source_direction(s.stimulus[0], s.ground)
    a, e = s.ground.incline, s.stimulus[0].elevation
    # elevation is measured from the (inclined) ground plane, from the uphill side
    n = (0.0, -math.sin(a), math.cos(a))
    assert sum(x * y for x, y in zip(light, n)) == pytest.approx(math.sin(e))
    heat = source_direction(builtin_scene("heat-push").stimulus[0], builtin_scene("heat-push").ground)
    assert heat == pytest.approx((0.0, 0.0, -1.0))


def test_scene_and_stimulus_import_no_jax():
    code = ("import sys, rodmodel.scene, rodmodel.stimulus, rodmodel.measures; "
            "print('jax' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
