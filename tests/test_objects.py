"""Tests of the object library (paper Table 1), user-mesh loading and `pregrasp objects`."""

from __future__ import annotations

import argparse
import importlib.resources
import json
import logging
import math
import os
import tomllib
from pathlib import Path

import numpy as np
import pytest
import trimesh

from pregrasp.cli import main
from pregrasp.errors import MeshError, PregraspInputError, UnknownObjectError
from pregrasp.world import objects
from pregrasp.world.objects import (
    ObjectModel,
    add_object_arguments,
    library_names,
    load_library_object,
    load_mesh_object,
    parse_library,
    resolve_object,
)

# Paper Table 1, read column by column from the paper text (Table 2 confirms bat/stapler in O1
# and book/food in O2).
TABLE_1 = {
    "flat": ("cd", "credit_card", "ruler_15cm", "house_key"),
    "light_box": ("baseball_bat", "stapler", "tape_dispenser", "cassette_tape", "bed_linen_box", "hard_drive"),
    "heavy_box": ("dictionary", "keyboard_box", "vga_splitter", "food_container"),
    "cylinder": ("cookie_tin", "sugar_canister", "plant_pot", "water_jug"),
}
CATEGORY_OF = {name: category for category, names in TABLE_1.items() for name in names}


def _reference_json() -> Path | None:
    """The shared dimension reference, if this checkout has it next to it."""
    candidates = [os.environ.get("PREGRASP_REFERENCE_JSON"),
                  Path(__file__).resolve().parents[2] / "shared" / "reference" / "object_dimensions.json",
                  "/work/shared/reference/object_dimensions.json"]
    for candidate in candidates:
        if candidate and Path(candidate).is_file():
            return Path(candidate)
    return None


def _package_data() -> dict:
    text = importlib.resources.files("pregrasp.world").joinpath("data/objects.toml").read_text(encoding="utf-8")
    return tomllib.loads(text)


def _expected_extents_m(dims_mm: dict) -> np.ndarray:
    """Bounding-box size (x, y, z) implied by reference dims; the bat lies along x at its typical length."""
    if "x" in dims_mm:
        size = (dims_mm["x"], dims_mm["y"], dims_mm["z"])
    elif "typical_length" in dims_mm:
        size = (dims_mm["typical_length"], dims_mm["diameter_max"], dims_mm["diameter_max"])
    elif "top_diameter" in dims_mm:
        widest = max(dims_mm["top_diameter"], dims_mm["bottom_diameter"])
        size = (widest, widest, dims_mm["height"])
    elif "thickness" in dims_mm:
        size = (dims_mm["diameter"], dims_mm["diameter"], dims_mm["thickness"])
    else:
        size = (dims_mm["diameter"], dims_mm["diameter"], dims_mm["height"])
    return np.array(size) / 1000.0


def _inside_any(parts: tuple[trimesh.Trimesh, ...], points: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Which points lie in at least one convex part (half-space test on each part's faces)."""
    inside = np.zeros(len(points), dtype=bool)
    for part in parts:
        planes = np.column_stack((part.face_normals, np.einsum("ij,ij->i", part.face_normals, part.triangles[:, 0])))
        planes = np.unique(np.round(planes, 9), axis=0)  # coplanar triangles share one plane
        inside |= np.all(points @ planes[:, :3].T <= planes[:, 3] + tol, axis=1)
    return inside


def _union_volume(parts: tuple[trimesh.Trimesh, ...], counts: tuple[int, int, int] = (40, 40, 40)) -> float:
    """Volume of the union of convex parts, by counting cell centres of a grid over their bounds."""
    low = np.min([part.bounds[0] for part in parts], axis=0)
    high = np.max([part.bounds[1] for part in parts], axis=0)
    axes = [low[i] + (np.arange(counts[i]) + 0.5) * (high[i] - low[i]) / counts[i] for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    cell = np.prod((high - low) / np.array(counts))
    return float(_inside_any(parts, grid).sum() * cell)


# ------------------------------------------------------------------------------------------
# The library


def test_library_has_the_18_table_1_objects_in_order():
    assert library_names() == tuple(name for names in TABLE_1.values() for name in names)


@pytest.mark.parametrize("name", library_names())
def test_extents_match_package_data_within_1_percent(name):
    spec = _package_data()[name]
    expected = _expected_extents_m(spec["dims_mm"])
    np.testing.assert_allclose(load_library_object(name).extents, expected, rtol=0.01)


def test_package_data_and_extents_match_reference_json():
    path = _reference_json()
    if path is None:
        pytest.skip("shared reference object_dimensions.json not present in this checkout")
    reference = {entry["name"]: entry for entry in json.loads(path.read_text())}
    data = _package_data()
    assert sorted(entry["reference_name"] for entry in data.values()) == sorted(reference)
    for name, entry in data.items():
        ref = reference[entry["reference_name"]]
        assert entry["dims_mm"] == pytest.approx(ref["dims_mm"]), name
        assert entry["mass_g"] == pytest.approx(ref["mass_g"]), name
        model = load_library_object(name)
        np.testing.assert_allclose(model.extents, _expected_extents_m(ref["dims_mm"]), rtol=0.01, err_msg=name)
        assert model.mass == pytest.approx(ref["mass_g"] / 1000.0), name


def test_masses_equal_the_reference():
    # object_dimensions.json: CD 16 g, credit card 5 g, bat 880 g, hard drive 600 g, jug 3850 g
    for name, kilograms in {"cd": 0.016, "credit_card": 0.005, "baseball_bat": 0.88, "hard_drive": 0.6,
                            "water_jug": 3.85}.items():
        assert load_library_object(name).mass == pytest.approx(kilograms, rel=1e-12)
    for name, entry in _package_data().items():
        assert load_library_object(name).mass == pytest.approx(entry["mass_g"] / 1000.0, rel=1e-12)


def test_categories_follow_table_1():
    assert {name: load_library_object(name).category for name in library_names()} == CATEGORY_OF


@pytest.mark.parametrize("name", library_names())
def test_library_geometry_is_closed_centred_and_decomposed(name):
    model = load_library_object(name)
    assert model.mesh.is_watertight and model.mesh.volume > 0
    np.testing.assert_allclose(model.mesh.bounds.mean(axis=0), 0.0, atol=1e-12)
    assert model.friction == pytest.approx(0.4)
    for part in model.convex_parts:
        assert part.is_watertight and part.is_convex and part.volume > 0
    convex = model.mesh.volume >= 0.99 * model.mesh.convex_hull.volume
    assert (len(model.convex_parts) == 1) == convex
    assert _union_volume(model.convex_parts) == pytest.approx(model.mesh.volume, rel=0.03)


def test_cd_is_an_annulus_with_its_hole():
    cd = load_library_object("cd")
    outer, inner, thickness = 0.060, 0.0075, 0.0012  # ECMA-130: 120 mm, 15 mm hole, 1.2 mm
    assert cd.mesh.volume == pytest.approx(math.pi * (outer**2 - inner**2) * thickness, rel=0.02)
    assert not cd.mesh.contains([[0.0, 0.0, 0.0]])[0]
    assert cd.mesh.contains([[0.03, 0.0, 0.0]])[0]
    assert len(cd.convex_parts) > 1
    union = _union_volume(cd.convex_parts, counts=(240, 240, 4))
    assert union == pytest.approx(cd.mesh.volume, rel=0.03)
    # the sector hulls fill the hole by less than 0.5 mm: a circle 0.5 mm inside the hole is free
    angles = np.linspace(0.0, 2.0 * np.pi, 720, endpoint=False)
    ring = np.column_stack(((inner - 0.0005) * np.cos(angles), (inner - 0.0005) * np.sin(angles), np.zeros(720)))
    assert not _inside_any(cd.convex_parts, ring).any()
    assert not _inside_any(cd.convex_parts, np.zeros((1, 3))).any()


def _end_radii(mesh: trimesh.Trimesh, axis: int) -> tuple[float, float]:
    """Largest distance from the axis among vertices on the low and the high end face."""
    vertices = mesh.vertices
    others = [i for i in range(3) if i != axis]
    radius = np.linalg.norm(vertices[:, others], axis=1)
    low = np.isclose(vertices[:, axis], vertices[:, axis].min())
    high = np.isclose(vertices[:, axis], vertices[:, axis].max())
    return float(radius[low].max()), float(radius[high].max())


def test_bat_lies_along_x_with_handle_and_barrel_radii():
    bat = load_library_object("baseball_bat")
    assert int(np.argmax(bat.extents)) == 0
    assert bat.extents[0] == pytest.approx(0.850, rel=0.01)  # typical 33-34 in bat
    assert bat.extents[1] == pytest.approx(bat.extents[2])  # round section, axis horizontal
    handle, barrel = _end_radii(bat.mesh, axis=0)
    assert handle == pytest.approx(0.0125, rel=0.01)  # 25 mm handle
    assert barrel == pytest.approx(0.03315, rel=0.01)  # 2.61 in = 66.3 mm barrel
    end_faces = bat.mesh.vertices[np.isclose(np.abs(bat.mesh.vertices[:, 0]), 0.425)]
    np.testing.assert_allclose(end_faces[:, 1:].mean(axis=0), 0.0, atol=1e-9)  # axis at y = z = 0
    assert len(bat.convex_parts) >= 2  # the handle-to-barrel taper is not convex


def test_plant_pot_stands_on_its_small_end():
    pot = load_library_object("plant_pot")
    bottom, top = _end_radii(pot.mesh, axis=2)
    assert bottom == pytest.approx(0.055, rel=0.01)
    assert top == pytest.approx(0.076, rel=0.01)
    assert len(pot.convex_parts) == 1


def test_water_jug_stands_with_a_neck():
    jug = load_library_object("water_jug")
    assert int(np.argmax(jug.extents)) == 2
    bottom, top = _end_radii(jug.mesh, axis=2)
    assert bottom > 0.075 and top == pytest.approx(0.020, rel=0.01)  # rounded-square base, 40 mm neck
    assert jug.mesh.volume > 0.003785  # holds a US gallon


def test_library_objects_are_cached_frozen_and_deterministic():
    cd = load_library_object("cd")
    assert load_library_object("CD") is cd and load_library_object("15-cm ruler").name == "ruler_15cm"
    with pytest.raises(ValueError):
        cd.mesh.vertices[0, 0] = 1.0
    with pytest.raises(AttributeError):
        cd.mesh.apply_translation((0.1, 0.0, 0.0))
    with pytest.raises(AttributeError):
        cd.convex_parts[0].apply_scale(2.0)
    moved = cd.mesh.copy()
    moved.apply_translation((0.1, 0.0, 0.0))
    assert moved.bounds[0, 0] == pytest.approx(0.04) and cd.mesh.bounds[0, 0] == pytest.approx(-0.06)
    vertices = np.array(cd.mesh.vertices)
    objects._build_library_object.cache_clear()
    rebuilt = load_library_object("cd")
    assert rebuilt is not cd
    np.testing.assert_array_equal(rebuilt.mesh.vertices, vertices)


# ------------------------------------------------------------------------------------------
# The data file


_GOOD_ENTRY = """
[thing]
reference_name = "thing"
shape = "box"
category = "flat"
mass_g = 10
dims_mm = { x = 10, y = 20, z = 1 }
source = "test"
"""


def test_parse_library_accepts_a_minimal_entry():
    spec = parse_library(_GOOD_ENTRY, "good.toml")["thing"]
    assert spec.mass_kg == pytest.approx(0.01) and spec.dims_mm["y"] == 20


@pytest.mark.parametrize(("text", "words"), [
    (_GOOD_ENTRY + 'colour = "red"\n', ["[thing]", "unknown key 'colour'"]),
    (_GOOD_ENTRY.replace("mass_g = 10\n", ""), ["[thing]", "missing field 'mass_g'"]),
    (_GOOD_ENTRY.replace("z = 1", "z = 0"), ["thing.dims_mm.z", "positive"]),
    (_GOOD_ENTRY.replace("z = 1", "z = -2"), ["thing.dims_mm.z", "positive"]),
    (_GOOD_ENTRY.replace("z = 1", "w = 1"), ["thing.dims_mm", "unknown key 'w'"]),
    (_GOOD_ENTRY.replace('"box"', '"sphere"'), ["thing.shape", "unknown shape"]),
    (_GOOD_ENTRY.replace('"flat"', '"heavy"'), ["thing.category", "flat, light_box, heavy_box, cylinder"]),
    (_GOOD_ENTRY.replace("mass_g = 10", "mass_g = -1"), ["thing.mass_g", "positive"]),
    ("[thing\n", ["not valid TOML"]),
])
def test_parse_library_names_file_and_field(text, words):
    with pytest.raises(objects.ObjectLibraryError) as caught:
        parse_library(text, "bad.toml")
    message = str(caught.value)
    assert message.startswith("bad.toml: ") and "\n" not in message
    for word in words:
        assert word in message


def test_parse_library_checks_geometric_consistency():
    text = _GOOD_ENTRY.replace('"box"', '"disc_with_hole"').replace(
        "dims_mm = { x = 10, y = 20, z = 1 }", "dims_mm = { diameter = 10, thickness = 1, hole_diameter = 12 }")
    with pytest.raises(objects.ObjectLibraryError, match="hole_diameter"):
        parse_library(text, "bad.toml")


# ------------------------------------------------------------------------------------------
# User meshes


def _box_mm(tmp_path: Path, suffix: str) -> Path:
    """A 20 x 30 x 40 mm box whose centre is at (100, 200, 300) mm, written in millimetres."""
    box = trimesh.creation.box(extents=(20.0, 30.0, 40.0))
    box.apply_translation((100.0, 200.0, 300.0))
    path = tmp_path / f"box{suffix}"
    box.export(path)
    return path


@pytest.mark.parametrize("suffix", [".stl", ".obj", ".ply"])
def test_load_mesh_object_converts_mm_and_recentres(tmp_path, suffix):
    model = load_mesh_object(_box_mm(tmp_path, suffix), mass=0.3, units="mm")
    assert isinstance(model, ObjectModel) and model.name == "box" and model.category is None
    np.testing.assert_allclose(model.extents, (0.020, 0.030, 0.040), rtol=1e-9)
    np.testing.assert_allclose(model.mesh.bounds, [[-0.01, -0.015, -0.02], [0.01, 0.015, 0.02]], atol=1e-12)
    assert model.mass == 0.3 and len(model.convex_parts) == 1
    assert model.convex_parts[0].volume == pytest.approx(0.02 * 0.03 * 0.04, rel=1e-9)
    with pytest.raises(AttributeError):
        model.mesh.apply_scale(2.0)


def test_load_mesh_object_units_cm_and_name(tmp_path):
    model = load_mesh_object(_box_mm(tmp_path, ".stl"), mass=1, units="cm", name="crate")
    np.testing.assert_allclose(model.extents, (0.20, 0.30, 0.40), rtol=1e-9)
    assert model.name == "crate"


def _message(error_type: type[Exception], function, *args, **kwargs) -> str:
    with pytest.raises(error_type) as caught:
        function(*args, **kwargs)
    message = str(caught.value)
    assert "\n" not in message
    return message


def test_mesh_errors_name_the_file_and_the_fix(tmp_path):
    missing = tmp_path / "nothing.stl"
    message = _message(MeshError, load_mesh_object, missing, 1.0)
    assert str(missing) in message and "check the path" in message

    empty = tmp_path / "empty.stl"
    empty.write_bytes(b"")
    message = _message(MeshError, load_mesh_object, empty, 1.0)
    assert str(empty) in message and "empty" in message and "export" in message

    corrupt = tmp_path / "corrupt.stl"
    corrupt.write_bytes(bytes(range(256)) * 3)
    message = _message(MeshError, load_mesh_object, corrupt, 1.0)
    assert str(corrupt) in message and "re-export" in message

    points = tmp_path / "points.obj"
    points.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    message = _message(MeshError, load_mesh_object, points, 1.0)
    assert str(points) in message and "no triangles" in message

    nan = tmp_path / "nan.obj"
    nan.write_text("v 0 0 0\nv nan 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")
    message = _message(MeshError, load_mesh_object, nan, 1.0)
    assert str(nan) in message and "NaN or infinite" in message

    unknown = tmp_path / "box.txt"
    unknown.write_text("solid")
    message = _message(MeshError, load_mesh_object, unknown, 1.0)
    assert "STL, OBJ or PLY" in message


def test_mesh_size_errors_suggest_units(tmp_path):
    millimetres = _box_mm(tmp_path, ".stl")  # 300 mm across its centre offset, 40 mm extent
    big = trimesh.creation.box(extents=(500.0, 400.0, 300.0))  # a 0.5 m box written in mm
    big_path = tmp_path / "big.stl"
    big.export(big_path)
    message = _message(MeshError, load_mesh_object, big_path, 1.0, units="m")
    assert str(big_path) in message and "wrong units" in message and "--units mm" in message

    tiny = trimesh.creation.box(extents=(0.2, 0.1, 0.1))  # a 0.2 m box read as millimetres
    tiny_path = tmp_path / "tiny.stl"
    tiny.export(tiny_path)
    message = _message(MeshError, load_mesh_object, tiny_path, 1.0, units="mm")
    assert str(tiny_path) in message and "wrong units" in message and "--units m" in message

    message = _message(MeshError, load_mesh_object, millimetres, 1.0, units="in")
    assert "--units" in message and "m, cm, mm" in message and str(millimetres) in message


@pytest.mark.parametrize("mass", [0, -1.0, float("nan"), float("inf"), "heavy", None, True])
def test_bad_mass_names_the_flag(tmp_path, mass):
    message = _message(PregraspInputError, load_mesh_object, _box_mm(tmp_path, ".stl"), mass, units="mm")
    assert "--mass" in message and "kilograms" in message


def test_open_mesh_with_duplicate_faces_loads_with_hull_parts(tmp_path, caplog):
    box = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    faces = np.vstack((box.faces[2:], box.faces[2:4]))  # one side open, two faces repeated
    path = tmp_path / "open.obj"
    trimesh.Trimesh(box.vertices, faces, process=False).export(path)
    with caplog.at_level(logging.WARNING, logger="pregrasp.world.objects"):
        model = load_mesh_object(path, mass=0.5)
    assert not model.mesh.is_watertight
    assert len(model.mesh.faces) == 10
    assert len(model.convex_parts) == 1
    assert model.convex_parts[0].volume == pytest.approx(0.001, rel=1e-9)
    assert "not closed" in caplog.text


def test_flat_mesh_is_rejected(tmp_path):
    path = tmp_path / "flat.obj"
    path.write_text("v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nf 1 2 3\n")
    message = _message(MeshError, load_mesh_object, path, 0.1)
    assert str(path) in message and "flat" in message


def _l_shape_path(tmp_path: Path) -> Path:
    """An L-shaped plate (two 100 x 30 mm arms, 30 mm thick), written in metres: not convex."""
    outline = np.array([[0, 0], [0.1, 0], [0.1, 0.03], [0.03, 0.03], [0.03, 0.1], [0, 0.1], [0.012, 0.012]])
    fan = np.array([[6, i, (i + 1) % 6] for i in range(6)])
    mesh = trimesh.creation.extrude_triangulation(outline, fan, 0.03)
    path = tmp_path / "ell.stl"
    mesh.export(path)
    return path


def test_non_convex_user_mesh_is_decomposed(tmp_path):
    path = _l_shape_path(tmp_path)
    model = load_mesh_object(path, mass=0.2)
    volume = 0.03 * (0.1 * 0.03 + 0.07 * 0.03)
    assert model.mesh.volume == pytest.approx(volume, rel=1e-6)  # STL stores float32
    assert 1 < len(model.convex_parts) <= 16
    for part in model.convex_parts:
        assert part.is_watertight and part.is_convex
    assert _union_volume(model.convex_parts) == pytest.approx(volume, rel=0.10)
    again = load_mesh_object(path, mass=0.2)
    assert [len(p.vertices) for p in again.convex_parts] == [len(p.vertices) for p in model.convex_parts]


def test_failed_decomposition_falls_back_to_the_hull(tmp_path, monkeypatch, caplog):
    import coacd

    def broken(*args, **kwargs):
        raise RuntimeError("boom")

    monkeypatch.setattr(coacd, "run_coacd", broken)
    path = _l_shape_path(tmp_path)
    with caplog.at_level(logging.WARNING, logger="pregrasp.world.objects"):
        model = load_mesh_object(path, mass=0.2)
    assert len(model.convex_parts) == 1
    assert model.convex_parts[0].volume == pytest.approx(model.mesh.convex_hull.volume)
    assert "failed" in caplog.text and str(path) in caplog.text


# ------------------------------------------------------------------------------------------
# Command-line helpers and `pregrasp objects`


def test_resolve_object(tmp_path):
    assert resolve_object("cd", None, None).name == "cd"
    path = _box_mm(tmp_path, ".ply")
    assert resolve_object(None, str(path), 0.2, units="mm").extents[2] == pytest.approx(0.04)
    with pytest.raises(PregraspInputError, match="not both"):
        resolve_object("cd", str(path), 0.2)
    with pytest.raises(PregraspInputError, match="--mass"):
        resolve_object(None, str(path), None)
    with pytest.raises(PregraspInputError, match="--mesh FILE --mass KG"):
        resolve_object(None, None, None)
    with pytest.raises(PregraspInputError, match="--mass"):
        resolve_object("cd", None, 0.3)


def test_unknown_object_lists_known_names():
    with pytest.raises(UnknownObjectError) as caught:
        resolve_object("frisbee", None, None)
    message = str(caught.value)
    assert "'frisbee'" in message and all(name in message for name in library_names())
    assert "did you mean 'cd'" in _message(UnknownObjectError, load_library_object, "cdd")


def test_add_object_arguments():
    parser = argparse.ArgumentParser()
    add_object_arguments(parser)
    args = parser.parse_args(["cd"])
    assert (args.object, args.mesh, args.mass, args.units) == ("cd", None, None, "m")
    args = parser.parse_args(["--mesh", "part.stl", "--mass", "0.25", "--units", "mm"])
    assert (args.object, args.mesh, args.mass, args.units) == (None, "part.stl", 0.25, "mm")


def test_objects_command_json(capsys):
    assert main(["objects", "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    rows = payload["objects"]
    assert len(rows) == 18 and [row["name"] for row in rows] == list(library_names())
    assert {row["name"]: row["category"] for row in rows} == CATEGORY_OF
    cd = rows[0]
    assert set(cd) == {"name", "category", "mass_kg", "extents_m", "convex_parts"}
    assert cd["mass_kg"] == 0.016 and cd["extents_m"] == pytest.approx([0.12, 0.12, 0.0012])
    assert cd["convex_parts"] == len(load_library_object("cd").convex_parts) > 1


def test_objects_command_table(capsys):
    assert main(["objects"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[:2] == ["name", "category"] and len(lines) == 2 + 18
    assert lines[2].split()[:3] == ["cd", "flat", "0.016"]


def test_only_bodies_of_revolution_lying_down_have_a_roll_axis():
    assert load_library_object("baseball_bat").roll_axis == 0
    for name in ("stapler", "cookie_tin", "plant_pot", "cd"):
        assert load_library_object(name).roll_axis is None, name
