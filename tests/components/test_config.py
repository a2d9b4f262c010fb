import numpy as np
import pytest
import yaml

from components.config import (
    MAX_CONFIG_BYTES,
    MAX_YAML_DEPTH,
    ConfigError,
    FolderName,
    Seed,
    SomePath,
    apply_overrides,
    config_hash,
    dump,
    flatten,
    load,
    read_yaml,
    validate,
)
from components.objects import ObjectConfig, ObjectResized, known_objects, load_object


def test_the_four_paper_objects_load_with_their_extents():
    assert known_objects() == ["banana", "cracker_box", "mug", "mustard_bottle"]
    box = load_object("cracker_box")
    # the extents of the YCB collision mesh at rest (the authors' visual-mesh box was 0.1636 x 0.2138)
    assert box.size_xy == (0.1661, 0.2159) and box.mass == pytest.approx(0.411) and box.geometry == "mesh"


def test_overrides_change_values_and_are_typed():
    box = load_object("cracker_box", ["geometry=primitives", "mass=0.5", "size_xy=[0.2, 0.3]"])
    assert box.mass == 0.5 and box.size_xy == (0.2, 0.3)


def test_unknown_key_names_the_key_and_lists_allowed_ones():
    with pytest.raises(ConfigError) as e:
        load_object("mug", ["colour=red"])
    msg = str(e.value)
    assert "colour" in msg and "unknown key" in msg and "allowed keys" in msg and "mass" in msg


@pytest.mark.parametrize(
    "override, words",
    [
        ("mass=-1", ["mass", "-1", "greater than 0"]),
        ("mass=heavy", ["mass", "heavy", "number"]),
        ("friction=5", ["friction", "5", "less than or equal to 2"]),
        ("size_xy=[0.1]", ["size_xy"]),
    ],
)
def test_bad_values_name_key_value_and_what_is_allowed(override, words):
    with pytest.raises(ConfigError) as e:
        load_object("mug", [override])
    for w in words:
        assert w in str(e.value)


def test_unknown_object_lists_known_ones():
    with pytest.raises(ConfigError, match="known objects: banana, cracker_box"):
        load_object("teapot")


def test_malformed_overrides_are_rejected():
    for bad in ["mass", "=3", "a..b=1"]:
        with pytest.raises(ConfigError):
            apply_overrides({}, [bad])
    with pytest.raises(ConfigError, match="not a section"):
        apply_overrides({"mass": 1}, ["mass.x=2"])


def test_dump_round_trips_and_hash_tracks_content(tmp_path):
    box = load_object("cracker_box")
    path = tmp_path / "box.yaml"
    path.write_text(dump(box))
    again = load(ObjectConfig, path)
    assert again == box and config_hash(again) == config_hash(box)
    assert config_hash(load_object("cracker_box", ["mass=0.4"])) != config_hash(box)
    assert flatten(box)["size_xy"] == [0.1661, 0.2159]
    assert yaml.safe_load(dump(box))["name"] == "cracker_box"


def test_missing_required_key_and_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="name: required key is missing"):
        validate(ObjectConfig, {"size_xy": [1, 1], "height": 1, "mass": 1})
    with pytest.raises(ConfigError, match="not found"):
        load(ObjectConfig, tmp_path / "nope.yaml")


def test_a_cross_field_check_reports_its_message_not_the_whole_section():
    from orchestration.sweep.config import load_sweep

    with pytest.raises(ConfigError) as e:
        load_sweep("quick", ["data.n_pool=50"])
    msg = str(e.value)
    assert "data.n_pool is only 50" in msg and "description" not in msg


def test_a_config_and_its_json_form_hash_alike():
    """One hash for a model and its JSON dump: `learn` hashes the model, a sweep cell its dumped config."""
    box = load_object("cracker_box")
    assert config_hash(box) == config_hash(box.model_dump(mode="json"))
    assert len(config_hash(box)) == 12


@pytest.mark.parametrize("name", known_objects())
def test_a_validated_object_validates_to_itself(name: str):
    """A cell carries its object as JSON and a worker validates it again: it must get the same
    object (primitives rescaled once to the mesh's extents are not rescaled again)."""
    obj = load_object(name)
    again = ObjectConfig.model_validate(obj.model_dump(mode="json"))
    assert again.model_dump(mode="json") == obj.model_dump(mode="json")


def test_a_size_override_says_it_scales_the_primitives():
    with pytest.warns(ObjectResized, match=r"scaled by \[1\.204, 1\.39, 1\.0\]"):
        box = load_object("cracker_box", ["geometry=primitives", "size_xy=[0.2, 0.3]"])
    lo, hi = box.bounds()
    np.testing.assert_allclose((hi - lo)[:2], [0.2, 0.3])


def _bomb(levels: int) -> str:
    """A YAML alias bomb: `levels` anchors of 9 references each, 9**levels values once expanded."""
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, levels)]
    return "\n".join(lines) + "\n"


def test_an_alias_bomb_is_refused_from_its_text_before_anything_is_built(tmp_path):
    import tracemalloc

    path = tmp_path / "bomb.yaml"
    path.write_text(_bomb(9))  # 1 kB, 387 million values once expanded
    assert path.stat().st_size < 1200
    tracemalloc.start()
    with pytest.raises(ConfigError) as e:
        read_yaml(path)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 2_000_000, peak  # the expansion is counted, never built
    assert str(path) in str(e.value) and "aliases" in str(e.value) and len(str(e.value)) < 300
    small = tmp_path / "small.yaml"  # aliases as configs use them are fine
    small.write_text(_bomb(3) + "b: {<<: {k: 1}, j: 2}\n")
    assert read_yaml(small)["a2"][0][0] == ["x"] * 9 and read_yaml(small)["b"] == {"k": 1, "j": 2}


@pytest.mark.parametrize("text, words", [
    ("a: 1\nb: 2\na: 3\n", ["line 3", "'a' appears twice", "first on line 1"]),
    ("a: {b: 1, b: 2}\n", ["'b' appears twice"]),
    ("a: " + "[" * 20_000 + "]" * 20_000 + "\n", ["nest"]),
    ("a: " + "[" * (MAX_YAML_DEPTH + 1) + "]" * (MAX_YAML_DEPTH + 1) + "\n", [f"nested more than {MAX_YAML_DEPTH}"]),
    ("a: [1, 2\n", ["not valid YAML", "line 2"]),
])
def test_a_config_the_loader_must_not_take_is_one_line_naming_the_file(tmp_path, text, words):
    path = tmp_path / "c.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as e:
        read_yaml(path)
    msg = str(e.value)
    assert msg.startswith(str(path)) and "\n" not in msg, msg
    for w in words:
        assert w in msg, msg


def test_merge_keys_may_override_what_they_merge(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text("base: &b {x: 1, y: 2}\nc: {<<: *b, y: 3}\n")
    assert read_yaml(path)["c"] == {"x": 1, "y": 3}


def test_text_that_is_not_utf8_and_an_oversized_file_are_refused(tmp_path):
    latin = tmp_path / "latin.yaml"
    latin.write_bytes("name: café\n".encode("latin-1"))
    with pytest.raises(ConfigError, match=r"not UTF-8 text \(byte 0xe9 at offset 9\)"):
        read_yaml(latin)
    big = tmp_path / "big.yaml"
    big.write_text("a: " + "x" * MAX_CONFIG_BYTES + "\n")
    with pytest.raises(ConfigError, match="is not a config"):
        read_yaml(big)


def test_an_error_quotes_a_long_value_clipped():
    long = "[" + ",".join(["1"] * 50_000) + "]"
    with pytest.raises(ConfigError) as e:
        load_object("mug", [f"size_xy={long}"])
    assert len(str(e.value)) < 600 and f"({len(str([1] * 50_000)):,} characters)" in str(e.value)
    with pytest.raises(ConfigError) as e:
        apply_overrides({}, ["x" * 100_000])
    assert len(str(e.value)) < 300


@pytest.mark.parametrize("kind, good, bad", [
    (Seed, [0, 2**32 - 1], [-1, 2**32, 10**20]),
    (FolderName, ["smoke", "my-sweep.v2", "a..b"], ["", ".", "..", ".hidden", "-x", "a/b", "a b", "é"]),
    (SomePath, ["results/datasets", "/tmp", "."], ["", "  "]),
])
def test_the_config_types_for_seeds_folder_names_and_paths(kind, good, bad):
    from pydantic import TypeAdapter, ValidationError

    adapter = TypeAdapter(kind)
    for v in good:
        assert adapter.validate_python(v) == v
    for v in bad:
        with pytest.raises(ValidationError):
            adapter.validate_python(v)
