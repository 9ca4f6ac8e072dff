"""Properties of the layout and config loaders on random input (Hypothesis): whatever a file
holds, loading it either gives a valid object or raises a ValueError that names the field,
never another exception; and valid documents survive a round trip."""

import json
import math
import tomllib

from hypothesis import example, given, settings
from hypothesis import strategies as st

from agent.runs.config import RunConfig, config_from_dict, to_dict, to_toml
from lettuce_mj.beds.layout import LayoutError, layout_from_dict
from lettuce_mj.resources import asset_path

FAST = settings(max_examples=80, deadline=None)
DEFAULT_LAYOUT = json.loads(asset_path("default_bed.json").read_text())
DEFAULT_CONFIG = to_dict(RunConfig())

json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12,
)


def _dotted_paths(tree: dict, prefix: str = "") -> list[str]:
    paths = []
    for key, value in tree.items():
        paths.append(f"{prefix}{key}")
        if isinstance(value, dict):
            paths += _dotted_paths(value, f"{prefix}{key}.")
    return paths


def _replaced(tree: dict, path: str, value: object) -> dict:
    """A deep copy of ``tree`` with the dotted ``path`` set to ``value``."""
    copy = json.loads(json.dumps(tree))
    *parents, last = path.split(".")
    node = copy
    for key in parents:
        node = node[key]
    node[last] = value
    return copy


@FAST
@given(document=json_values)
def test_any_json_document_is_a_layout_or_a_layout_error(document):
    try:
        layout_from_dict(document)
    except LayoutError as error:
        assert str(error)


LAYOUT_PATHS = _dotted_paths({k: v for k, v in DEFAULT_LAYOUT.items() if k != "plants"})
PLANT_FIELDS = sorted(DEFAULT_LAYOUT["plants"][0])


@FAST
@given(path=st.sampled_from(LAYOUT_PATHS), value=json_values)
def test_one_wrong_layout_field_is_refused_naming_it_or_accepted(path, value):
    try:
        layout = layout_from_dict(_replaced(DEFAULT_LAYOUT, path, value))
    except LayoutError as error:
        assert path.split(".")[0] in str(error)
    else:
        assert layout_from_dict(layout.to_dict()) == layout  # what loads, round-trips


@FAST
@given(field=st.sampled_from(PLANT_FIELDS), value=json_values, index=st.integers(0, 23))
def test_one_wrong_plant_field_is_refused_naming_the_plant_or_accepted(field, value, index):
    document = json.loads(json.dumps(DEFAULT_LAYOUT))
    document["plants"][index][field] = value
    try:
        layout = layout_from_dict(document)
    except LayoutError as error:
        assert "plants" in str(error)
    else:
        assert len(layout.plants) == 24


def _get(tree: dict, path: str) -> object:
    for key in path.split("."):
        tree = tree[key]
    return tree


CONFIG_PATHS = [p for p in _dotted_paths(DEFAULT_CONFIG) if not isinstance(_get(DEFAULT_CONFIG, p), dict)]
CONFIG_SECTIONS = sorted(k for k, v in DEFAULT_CONFIG.items() if isinstance(v, dict))
config_values = (
    st.booleans() | st.integers() | st.floats() | st.text(max_size=12) | st.lists(st.integers(), max_size=3)
)


@FAST
@given(path=st.sampled_from(CONFIG_PATHS), value=config_values)
@example(path="simulator.layout", value="\x1f")  # found: to_toml wrote control characters raw
def test_one_config_value_is_refused_naming_its_key_or_accepted_and_finite(path, value):
    try:
        config = config_from_dict(_replaced(DEFAULT_CONFIG, path, value))
    except ValueError as error:
        assert path in str(error)
    else:
        numbers = [v for v in _leaves(to_dict(config)) if isinstance(v, float)]
        assert all(math.isfinite(v) for v in numbers)
        assert config_from_dict(tomllib.loads(to_toml(config))) == config  # round trip


def _leaves(tree: dict) -> list:
    return [
        leaf for value in tree.values() for leaf in (_leaves(value) if isinstance(value, dict) else [value])
    ]


@FAST
@given(key=st.text(min_size=1, max_size=10), section=st.sampled_from([None, *CONFIG_SECTIONS]))
def test_unknown_keys_are_refused_naming_them(key, section):
    values = {key: 1} if section is None else {section: {key: 1}}
    known = DEFAULT_CONFIG if section is None else DEFAULT_CONFIG[section]
    if key in known:
        return
    try:
        config_from_dict(values)
    except ValueError as error:
        assert repr(key if section is None else f"{section}.{key}") in str(error)
    else:
        raise AssertionError(f"unknown key {key!r} accepted")
