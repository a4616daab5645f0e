"""Property: every invalid config dict is refused naming its field; every valid one
round-trips through a TOML preset file unchanged."""

import math
import tomllib

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from ddpg.configuration.builder import build_config
from ddpg.configuration.models import RunConfig
from ddpg.configuration.presets import config_to_toml, describe_errors

finite = st.floats(allow_nan=False, allow_infinity=False, width=32)
not_finite = st.sampled_from([math.nan, math.inf, -math.inf])
wrong_type = st.sampled_from(["abc", [1], {"a": 1}])

# field path -> (valid values, invalid values)
FIELDS = {
    ("agent", "actor_lr"): (st.floats(1e-6, 1.0), st.one_of(st.floats(max_value=0.0), not_finite, wrong_type)),
    ("agent", "gamma"): (st.floats(0.0, 1.0), st.one_of(st.floats(min_value=1.001, max_value=1e9), not_finite)),
    ("agent", "tau"): (st.floats(1e-4, 1.0), st.one_of(st.floats(max_value=0.0), not_finite)),
    ("agent", "batch_size"): (st.integers(1, 4096), st.one_of(st.integers(max_value=0), wrong_type)),
    ("agent", "hidden"): (st.lists(st.integers(1, 512), min_size=1, max_size=4),
                          st.one_of(st.just([]), st.lists(st.integers(max_value=0), min_size=1, max_size=3))),
    ("agent", "target_networks"): (st.booleans(), st.just("sometimes")),
    ("agent", "noise", "sigma"): (st.floats(0.0, 10.0), st.one_of(st.floats(max_value=-1e-6), not_finite)),
    ("buffer", "size"): (st.integers(1, 2_000_000), st.one_of(st.integers(max_value=0), st.just(1.5), wrong_type)),
    ("train", "warmup_steps"): (st.integers(0, 10_000), st.integers(max_value=-1)),
    ("train", "eval_episodes"): (st.integers(1, 100), st.integers(max_value=0)),
    ("train", "seed"): (st.integers(0, 2**31 - 1), st.one_of(st.integers(max_value=-1), st.integers(min_value=2**31))),
    ("train", "unknown_knob"): (st.nothing(), st.integers()),
}
STRATEGIES = (
    st.one_of(
        st.just({"kind": "uniform"}),
        st.builds(lambda b: {"kind": "softmax", "beta": b}, st.floats(1e-3, 1e3)),
        st.builds(lambda x, r, w: {"kind": "stratified", "x": x, "ratio": r, "window": w},
                  st.floats(-10, 10), st.floats(0, 1), st.integers(2, 1000)),
    ),
    st.one_of(
        st.builds(lambda b: ({"kind": "softmax", "beta": b}, "beta"), st.one_of(st.floats(max_value=0.0), not_finite)),
        st.builds(lambda r: ({"kind": "stratified", "ratio": r}, "ratio"), st.floats(1.001, 1e6)),
        st.builds(lambda w: ({"kind": "stratified", "window": w}, "window"), st.integers(max_value=1)),
        st.just(({"kind": "uniform", "beta": 1.0}, "beta")),
    ),
)


@st.composite
def config_dicts(draw):
    data: dict = {"train": {"steps": 1000}}
    invalid: set[str] = set()
    for path, (good, bad) in FIELDS.items():
        choice = draw(st.sampled_from(["skip", "valid", "invalid"]))
        if choice == "skip" or (choice == "valid" and good.is_empty):
            continue
        value = draw(bad if choice == "invalid" else good)
        node = data
        for key in path[:-1]:
            node = node.setdefault(key, {})
        node[path[-1]] = value
        if choice == "invalid":
            invalid.add(".".join(path))
    if draw(st.booleans()):
        strategy, field = draw(STRATEGIES[1])
        invalid.add(f"buffer.strategy.{field}")
    else:
        strategy = draw(STRATEGIES[0])
    data.setdefault("buffer", {})["strategy"] = strategy
    return data, invalid


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(config_dicts())
def test_invalid_refused_with_path_valid_round_trips(tmp_path_factory, case):
    data, invalid = case
    try:
        config = RunConfig.model_validate(data)
    except ValidationError as exc:
        lines = describe_errors(exc)
        reported = {line.split(":", 1)[0] for line in lines}
        assert invalid, f"a valid dict was refused: {lines}"
        for path in invalid:
            assert any(r == path or r.startswith(path + ".") for r in reported), (path, lines)
        return
    assert not invalid, f"accepted although {invalid} are invalid"
    text = config_to_toml(config)
    assert RunConfig.model_validate(tomllib.loads(text)) == config
    path = tmp_path_factory.mktemp("preset") / "saved.toml"
    path.write_text(text)
    assert build_config(str(path)) == config
