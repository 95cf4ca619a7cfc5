"""Object features and category classifier (paper §5.1)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import trimesh

from pregrasp.classify import FEATURE_NAMES, ObjectFeatures, classify, classify_features, compute_features
from pregrasp.world.objects import load_library_object
from pregrasp.classify.model import ClassifierWeights, default_model_path, dumps, load_weights, weights_from_json
from pregrasp.classify.training import TrainingConfig, TrainingExample, posterior, train_classifier
from pregrasp.cli import main
from pregrasp.errors import ClassifierModelError, MeshError, PregraspInputError
from pregrasp.knowledge import load_database

CLASSES = ("flat", "light_box", "heavy_box", "cylinder")
#: Table 2 of the paper: the eight test objects and their categories.
TABLE2 = {"cd": "flat", "ruler_15cm": "flat", "baseball_bat": "light_box", "stapler": "light_box",
          "dictionary": "heavy_box", "food_container": "heavy_box", "cookie_tin": "cylinder", "water_jug": "cylinder"}
SMALL = TrainingConfig(samples_per_example=40, cover_samples=400, max_iter=150)


def box(x, y, z):
    return trimesh.creation.box((x, y, z))


def rounded_prism(x, y, h, rho, k=8):
    """Box with vertical edges rounded to radius rho, each quarter arc in k segments."""
    pts = []
    for cx, cy, a0 in ((x / 2 - rho, y / 2 - rho, 0), (-x / 2 + rho, y / 2 - rho, 90),
                       (-x / 2 + rho, -y / 2 + rho, 180), (x / 2 - rho, -y / 2 + rho, 270)):
        for a in np.radians(np.linspace(a0, a0 + 90, k + 1)):
            pts.append((cx + rho * np.cos(a), cy + rho * np.sin(a)))
    pts = np.array(pts)
    return trimesh.convex.convex_hull(np.vstack([np.c_[pts, np.full(len(pts), -h / 2)], np.c_[pts, np.full(len(pts), h / 2)]]))


def yawed(mesh, angle):
    m = mesh.copy()
    m.apply_transform(trimesh.transformations.rotation_matrix(angle, [0, 0, 1]))
    return m


# --- features (hand computations) --------------------------------------------------------------


def test_box_features():
    f = compute_features(box(0.2, 0.1, 0.05), 1.5)
    assert (f.length, f.width, f.height, f.mass) == pytest.approx((0.2, 0.1, 0.05, 1.5))
    assert f.curvature == pytest.approx(0.0, abs=1e-9)
    g = compute_features(yawed(box(0.1, 0.2, 0.05), 0.7), 1.5)  # yaw-invariant
    assert g.as_array() == pytest.approx(f.as_array(), abs=1e-9)


def test_cylinder_features():
    n, r = 64, 0.05
    f = compute_features(trimesh.creation.cylinder(radius=r, height=0.1, sections=n), 0.5)
    # the min-area rectangle of a regular 64-gon with circumradius r is 2 r cos(pi/64) wide
    assert f.length == pytest.approx(2 * r * np.cos(np.pi / n), rel=1e-6)
    assert f.width == pytest.approx(f.length)
    assert f.height == pytest.approx(0.1)
    # side normals at 2 pi k / n: sum of exp(4 i theta) over a regular n-gon vanishes (n >= 5)
    assert f.curvature == pytest.approx(1.0, abs=1e-9)


def test_disc_features():
    cd = trimesh.creation.annulus(r_min=0.0075, r_max=0.06, height=0.0012, sections=64)
    f = compute_features(cd, 0.016)
    assert f.height == pytest.approx(0.0012)
    assert f.length == pytest.approx(0.12 * np.cos(np.pi / 64), rel=1e-6)
    assert f.curvature == pytest.approx(1.0, abs=1e-9)


def test_rounded_box_curvature_is_the_rounded_share_of_the_side():
    x, y, h, rho, k = 0.15, 0.15, 0.25, 0.03, 8
    arcs = 4 * k * 2 * rho * np.sin(np.pi / (4 * k))  # perimeter of the polygonal arcs
    straight = 2 * (x - 2 * rho) + 2 * (y - 2 * rho)
    f = compute_features(rounded_prism(x, y, h, rho, k), 3.85)
    assert f.curvature == pytest.approx(arcs / (arcs + straight), abs=1e-9)


def test_curvature_stable_under_remeshing():
    coarse = compute_features(trimesh.creation.cylinder(radius=0.05, height=0.1, sections=12), 1.0).curvature
    fine = compute_features(trimesh.creation.cylinder(radius=0.05, height=0.1, sections=256), 1.0).curvature
    assert abs(coarse - fine) <= 0.05 * fine
    pot_coarse = compute_features(trimesh.creation.cone(radius=0.07, height=0.14, sections=16), 1.0).curvature
    pot_fine = compute_features(trimesh.creation.cone(radius=0.07, height=0.14, sections=200), 1.0).curvature
    assert abs(pot_coarse - pot_fine) <= 0.05 * pot_fine
    a = compute_features(rounded_prism(0.15, 0.1, 0.2, 0.02, k=4), 1.0).curvature
    b = compute_features(rounded_prism(0.15, 0.1, 0.2, 0.02, k=32), 1.0).curvature
    assert abs(a - b) <= 0.05 * b
    subdivided = box(0.2, 0.1, 0.05).subdivide().subdivide()
    assert compute_features(subdivided, 1.0).curvature == pytest.approx(0.0, abs=1e-9)


def test_curvature_separates_boxes_from_cylinders_and_lying_cylinders_look_like_boxes():
    rng = np.random.default_rng(0)
    scan = box(0.2, 0.1, 0.05).subdivide_to_size(0.005)
    scan.vertices += rng.normal(0.0, 0.0005, scan.vertices.shape)  # 0.5 mm scanner noise
    assert compute_features(scan, 1.0).curvature < 0.1
    can = trimesh.creation.cylinder(radius=0.033, height=0.12, sections=48).subdivide_to_size(0.005)
    can.vertices += rng.normal(0.0, 0.0005, can.vertices.shape)
    assert compute_features(can, 1.0).curvature > 0.9
    bat = trimesh.creation.cylinder(radius=0.03, height=0.8, sections=32)
    bat.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    assert compute_features(bat, 0.9).curvature == pytest.approx(0.0, abs=1e-6)
    assert compute_features(trimesh.creation.icosphere(3, radius=0.04), 0.1).curvature > 0.99


# --- bad meshes and masses ---------------------------------------------------------------------


def test_mesh_with_holes_and_duplicate_faces_is_classified():
    clean = box(0.2, 0.1, 0.05)
    holes = trimesh.Trimesh(clean.vertices, clean.faces[2:], process=False)
    dupes = trimesh.Trimesh(clean.vertices, np.vstack([clean.faces, clean.faces]), process=False)
    reference = compute_features(clean, 1.0).as_array()
    for mesh in (holes, dupes):
        assert compute_features(mesh, 1.0).as_array() == pytest.approx(reference, abs=1e-9)
        assert classify(mesh, 1.0).category in CLASSES


def test_meshes_without_volume_or_finite_vertices_are_refused():
    plane = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], [[0, 1, 2], [1, 3, 2]], process=False)
    with pytest.raises(MeshError, match="no volume: its extent along z is 0"):
        compute_features(plane.apply_scale(0.1), 1.0)
    wall = trimesh.Trimesh([[0, 0, 0], [0.1, 0, 0], [0, 0, 0.1]], [[0, 1, 2]], process=False)
    with pytest.raises(MeshError, match="extent along y"):
        compute_features(wall, 1.0)
    v = box(0.1, 0.1, 0.1).vertices.copy()
    v[3, 1] = np.nan
    with pytest.raises(MeshError, match="NaN or infinite"):
        compute_features(trimesh.Trimesh(v, box(0.1, 0.1, 0.1).faces, process=False), 1.0)
    v[3, 1] = np.inf
    with pytest.raises(MeshError, match="NaN or infinite"):
        compute_features(trimesh.Trimesh(v, box(0.1, 0.1, 0.1).faces, process=False), 1.0)
    with pytest.raises(MeshError, match="no faces"):
        compute_features(trimesh.Trimesh(), 1.0)
    with pytest.raises(MeshError, match="millimetres"):
        compute_features(box(120, 120, 1.2), 0.016)


@pytest.mark.parametrize("mass", [0.0, -1.0, float("nan"), float("inf"), "heavy"])
def test_bad_mass(mass):
    with pytest.raises(PregraspInputError, match="finite positive number of kg|must be a number"):
        compute_features(box(0.1, 0.1, 0.1), mass)


# --- model file --------------------------------------------------------------------------------


def shipped_json() -> dict:
    return json.loads(default_model_path().read_text())


def test_shipped_model_loads_and_matches_the_database():
    w = load_weights()
    assert w.feature_names == FEATURE_NAMES
    assert w.classes == CLASSES
    db = load_database()
    names = {e["name"]: e["category"] for e in w.training["examples"]}
    assert names == {n: c.name for c in db.categories.values() for n in c.examples}
    assert not set(names) & set(TABLE2)  # the test objects are not used for training


@pytest.mark.parametrize(
    "edit, field, text",
    [
        (lambda d: d["scaler_mean"].append(0.0), "scaler_mean", "has 6 entries for 5 features"),
        (lambda d: d["coefs"][0].append([0.0] * len(d["coefs"][0][0])), "coefs[0]", "has 6 input rows but receives 5 features"),
        (lambda d: d["feature_names"].append("colour"), "feature_names", "the model takes 6 features"),
        (lambda d: d["intercepts"][1].pop(), "intercepts[1]", "entries for 4 units"),
        (lambda d: d["coefs"].pop(), "intercepts", "one bias vector per layer"),
        (lambda d: d.update(activation="softsign"), "activation", "unknown activation"),
        (lambda d: d.pop("classes"), "classes", "missing field"),
    ],
)
def test_model_file_faults(edit, field, text):
    data = shipped_json()
    edit(data)
    with pytest.raises(ClassifierModelError) as info:
        weights_from_json(data, source="bad.json")
    assert str(info.value).startswith(f"bad.json: {field}: ") and text in str(info.value)


def test_model_file_not_json_or_nan(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text("{ not json")
    with pytest.raises(ClassifierModelError, match="bad.json: not valid JSON"):
        load_weights(path)
    data = shipped_json()
    path.write_text(json.dumps(data).replace(str(data["scaler_scale"][0]), "NaN", 1))
    with pytest.raises(ClassifierModelError, match="bad.json: not valid JSON"):
        load_weights(path)
    with pytest.raises(ClassifierModelError, match="not found"):
        load_weights(tmp_path / "missing.json")


def test_numpy_forward_pass_equals_scikit_learn():
    from sklearn.neural_network import MLPClassifier

    rng = np.random.default_rng(1)
    x = rng.normal(size=(200, 5))
    y = (x[:, 0] + x[:, 1] ** 2 > 0.5).astype(int) + (x[:, 2] > 1).astype(int) * 2
    for activation in ("tanh", "relu"):
        net = MLPClassifier((7, 5), activation=activation, solver="lbfgs", max_iter=300, random_state=0).fit(x, y)
        w = ClassifierWeights(FEATURE_NAMES, ("identity",) * 5, np.zeros(5), np.ones(5), tuple(net.coefs_),
                              tuple(net.intercepts_), activation, ("a", "b", "c", "d"))
        assert w.predict_proba(x) == pytest.approx(net.predict_proba(x), abs=1e-12)


# --- training ----------------------------------------------------------------------------------


def primitive_examples() -> list[TrainingExample]:
    """Stand-ins for the Table 1 examples, from their reference sizes (not the object library)."""
    a = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    rims = [np.c_[r * np.cos(a), r * np.sin(a), np.full(48, z)] for r, z in ((0.055, -0.07), (0.076, 0.07))]
    pot = trimesh.convex.convex_hull(np.vstack(rims))  # tapered: 110 mm at the bottom, 152 mm at the top
    items = [("credit_card", "flat", box(0.0856, 0.054, 0.00076), 0.005),
             ("house_key", "flat", box(0.057, 0.023, 0.002), 0.006),
             ("tape_dispenser", "light_box", box(0.15, 0.065, 0.075), 0.6),
             ("vga_splitter", "light_box", box(0.1, 0.06, 0.025), 0.2),
             ("bed_linen_box", "heavy_box", box(0.32, 0.26, 0.08), 1.2),
             ("hard_drive", "heavy_box", box(0.146, 0.1016, 0.0261), 0.6),
             ("sugar_canister", "cylinder", trimesh.creation.cylinder(radius=0.055, height=0.16, sections=48), 1.2),
             ("plant_pot", "cylinder", pot, 0.7)]
    return [TrainingExample(n, c, compute_features(m, mass, n)) for n, c, m, mass in items]


def test_training_is_deterministic():
    examples = primitive_examples()
    a = dumps(train_classifier(examples, CLASSES, SMALL))
    b = dumps(train_classifier(examples, CLASSES, SMALL))
    assert a == b
    c = dumps(train_classifier(examples, CLASSES, TrainingConfig(**{**SMALL.__dict__, "seed": 1})))
    assert c != a


def test_training_follows_the_noise_model():
    examples = primitive_examples()
    w = train_classifier(examples, CLASSES, SMALL)
    assert w.training["agreement_with_noise_model"] > 0.9
    for e in examples:
        assert classify_features(e.features, w).category == e.category
    # the model itself: a thin object of any outline is flat, a round one a cylinder
    p = posterior(examples, CLASSES, SMALL, np.array([[0.12, 0.12, 0.0012, 0.016, 1.0], [0.1, 0.1, 0.2, 0.5, 1.0]]))
    assert [CLASSES[i] for i in p.argmax(axis=1)] == ["flat", "cylinder"]
    with pytest.raises(PregraspInputError, match="no training example for cylinder"):
        train_classifier(examples[:6], CLASSES, SMALL)


# --- the eight test objects (Table 2) ----------------------------------------------------------

#: Table 2 objects by their reference sizes (object_dimensions.json) and ideal-shape curvature:
#: (length, width, height, mass, curvature). Bat: lying tapered cylinder (curvature ~0, see
#: features.py); water jug: 150 mm rounded square, classified for a round and a 30 mm-corner section.
TABLE2_FEATURES = {
    "cd": [(0.12, 0.12, 0.0012, 0.016, 1.0)],
    "ruler_15cm": [(0.165, 0.025, 0.002, 0.010, 0.0)],
    "baseball_bat": [(0.85, 0.0663, 0.0663, 0.88, 0.02), (1.067, 0.0663, 0.0663, 0.88, 0.02)],
    "stapler": [(0.2, 0.04, 0.06, 0.4, 0.0)],
    "dictionary": [(0.24, 0.175, 0.06, 1.5, 0.0)],
    "food_container": [(0.18, 0.12, 0.07, 0.1, 0.0), (0.18, 0.12, 0.07, 0.1, 0.16)],
    "cookie_tin": [(0.2, 0.2, 0.06, 0.45, 1.0)],
    "water_jug": [(0.15, 0.15, 0.255, 3.85, 1.0), (0.15, 0.15, 0.255, 3.85, 0.34)],
}


@pytest.mark.parametrize("name", sorted(TABLE2))
def test_table2_objects_from_reference_features(name):
    for row in TABLE2_FEATURES[name]:
        result = classify_features(ObjectFeatures(*row))
        assert result.category == TABLE2[name], (name, row, result.probabilities)


@pytest.mark.parametrize("name", sorted(TABLE2))
def test_table2_objects_from_the_library(name):
    obj = load_library_object(name)
    result = classify(obj.mesh, obj.mass, name=name)
    assert result.category == TABLE2[name], result.probabilities


def test_10k_face_meshes_are_classified():
    """The meshes `benchmarks/classify.py` times (target <= 50 ms each; timing is measured there,
    not here): a 10k-face cylinder is a cylinder; a noisy 10k-face scan gets a valid category."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("classify_bench", Path(__file__).resolve().parents[1] / "benchmarks" / "classify.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    meshes = bench.meshes()
    for mesh in meshes.values():
        assert 9_900 <= len(mesh.faces) <= 10_300
    assert classify(meshes["cylinder"], 1.0).category == "cylinder"
    result = classify(meshes["scan"], 1.0)
    assert result.category in result.probabilities and abs(sum(result.probabilities.values()) - 1.0) < 1e-6


# --- command line ------------------------------------------------------------------------------


def test_cli_classify_mesh_file(tmp_path, capsys):
    path = tmp_path / "tin.stl"
    trimesh.creation.cylinder(radius=100, height=60, sections=64).export(path)  # millimetres
    assert main(["classify", "--mesh", str(path), "--mass", "0.45", "--units", "mm", "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["category"] == "cylinder"
    assert set(payload["probabilities"]) == set(CLASSES)
    assert sum(payload["probabilities"].values()) == pytest.approx(1.0)
    assert payload["features"]["height"] == pytest.approx(0.06, rel=1e-6)
    assert list(payload["features"]) == list(FEATURE_NAMES)
    assert main(["classify", "--mesh", str(path), "--mass", "0.45", "--units", "mm"]) == 0
    assert "cylinder" in capsys.readouterr().out


@pytest.mark.parametrize(
    "args, pattern",  # the object library's wording when it is present, ours when it is not
    [
        (["--mass", "0"], r"finite positive number of kg|positive, finite number of kilograms"),
        (["--mass", "-2"], r"finite positive number of kg|positive, finite number of kilograms"),
        ([], r"is it in millimetres|--units mm"),
    ],
)
def test_cli_classify_bad_input(tmp_path, capsys, args, pattern):
    path = tmp_path / "tin.stl"
    trimesh.creation.cylinder(radius=100, height=60, sections=32).export(path)
    argv = ["classify", "--mesh", str(path)] + (args or ["--mass", "0.45"])
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and re.search(pattern, err)


def test_cli_classify_with_mismatched_model(tmp_path, capsys):
    mesh = tmp_path / "box.stl"
    box(0.2, 0.1, 0.05).export(mesh)
    data = shipped_json()
    data["scaler_mean"].append(0.0)
    model = tmp_path / "bad.json"
    model.write_text(json.dumps(data))
    before = model.read_bytes()
    assert main(["classify", "--mesh", str(mesh), "--mass", "1", "--model", str(model)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bad.json: scaler_mean: has 6 entries for 5 features" in err
    assert model.read_bytes() == before


def test_cli_train_classifier(tmp_path, capsys, monkeypatch):
    import pregrasp.classify.library as library
    import pregrasp.classify.training as training

    shipped = default_model_path().read_bytes()
    out = tmp_path / "model.json"
    out.write_text("keep me")
    assert main(["templates", "train-classifier", "--out", str(out)]) == 2
    assert "exists; add --force" in capsys.readouterr().err
    assert out.read_text() == "keep me"
    assert main(["templates", "train-classifier", "--out", str(tmp_path / "no" / "model.json")]) == 2
    assert "does not exist" in capsys.readouterr().err
    # with stand-in examples and a small network: writes a model that classifies
    examples = {e.name: e for e in primitive_examples()}
    monkeypatch.setattr(library, "training_examples", lambda pairs: [examples[n] for n, _ in pairs])
    monkeypatch.setattr(training, "TrainingConfig", lambda seed=0: TrainingConfig(**{**SMALL.__dict__, "seed": seed}))
    assert main(["templates", "train-classifier", "--out", str(out), "--force", "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert [e["name"] for e in payload["examples"]] == list(examples)
    assert load_weights(out).classes == CLASSES
    assert default_model_path().read_bytes() == shipped


def test_category_evidence_follows_the_database_assignment():
    """P(c) sums the probabilities of the classes the assignment maps to c: the identity keeps
    them, the §7.2 swap moves each to the swapped category, all-to-one gives it everything."""
    from pregrasp.classify import category_evidence

    p = {"flat": 0.7, "light_box": 0.2, "heavy_box": 0.06, "cylinder": 0.04}
    assert category_evidence(p, {c: c for c in p}) == p
    assert list(category_evidence(p, {c: c for c in p})) == ["flat", "light_box", "heavy_box", "cylinder"]
    swap = {"flat": "light_box", "light_box": "flat", "heavy_box": "cylinder", "cylinder": "heavy_box"}
    assert category_evidence(p, swap) == {"light_box": 0.7, "flat": 0.2, "cylinder": 0.06, "heavy_box": 0.04}
    assert category_evidence(p, {c: "single_class" for c in p}) == {"single_class": pytest.approx(1.0)}
    assert category_evidence(p, {"flat": "light_box"}) == pytest.approx({"light_box": 0.9, "heavy_box": 0.06, "cylinder": 0.04})
    for variant in ("categories", "misclassified", "single_class"):
        db = load_database(variant=variant)
        cd = load_library_object("cd")
        evidence = category_evidence(classify(cd.mesh, cd.mass).probabilities, db.assignment)
        assert next(iter(evidence)) == db.category_for("flat").name  # the classified category first
        assert set(evidence) <= set(db.categories) and sum(evidence.values()) == pytest.approx(1.0)
