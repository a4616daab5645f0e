"""Presets: TOML files holding (part of) a RunConfig, merged with overrides and validated.

A preset is named by the stem of a file in the presets folder (``pendulum-uniform``) or by a
path to any TOML file. ``--set dotted.path=value`` overrides reach every config field; the
value is read as a TOML literal (``0.5``, ``true``, ``[64, 64]``, ``"text"``) and taken as a
plain string when it is not one.
"""

from __future__ import annotations

import difflib
import os
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from ddpg import strategies
from ddpg.configuration.models import RunConfig
from ddpg.configuration.nearest import did_you_mean

MAX_PRESET_BYTES = 256 * 1024


class PresetError(ValueError):
    """A preset that cannot be found, read or parsed; the message is for the user."""


def presets_dir() -> Path:
    """$DDPG_TUI_PRESETS_DIR, else the presets an install carries as package data (the
    top-level ``presets/`` folder installed as ``ddpg/_presets``, see pyproject.toml), else,
    in a checkout or an editable install, that ``presets/`` folder itself."""
    env = os.environ.get("DDPG_TUI_PRESETS_DIR")
    if env:
        return Path(env)
    packaged = resources.files("ddpg") / "_presets"
    if isinstance(packaged, Path) and packaged.is_dir():
        return packaged
    return Path(__file__).resolve().parents[2] / "presets"


def preset_names() -> list[str]:
    folder = presets_dir()
    return sorted(p.stem for p in folder.glob("*.toml")) if folder.is_dir() else []


def _preset_path(name_or_path: str) -> Path:
    looks_like_path = name_or_path.endswith(".toml") or os.sep in name_or_path or "/" in name_or_path
    if looks_like_path:
        path = Path(name_or_path)
        if not path.is_file():
            raise PresetError(f"preset file {name_or_path!r} does not exist")
        return path
    path = presets_dir() / f"{name_or_path}.toml"
    if not path.is_file():
        hint = did_you_mean(name_or_path, preset_names()) or "; `ddpg-tui presets` lists them"
        raise PresetError(f"no preset named {name_or_path!r}{hint}")
    return path


def read_toml(path: Path) -> dict[str, Any]:
    size = path.stat().st_size
    if size > MAX_PRESET_BYTES:
        raise PresetError(f"{path}: {size:,} bytes is larger than a preset may be ({MAX_PRESET_BYTES:,})")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise PresetError(f"{path}: not a UTF-8 text file") from None
    except tomllib.TOMLDecodeError as exc:
        raise PresetError(f"{path}: malformed TOML: {exc}") from None


def load_preset(name_or_path: str) -> dict[str, Any]:
    return read_toml(_preset_path(name_or_path))


def deep_merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def flat_fields(data: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested tables as dotted fields: ``{"agent": {"tau": 0.01}}`` -> ``{"agent.tau": 0.01}``."""
    out: dict[str, Any] = {}
    for key, value in data.items():
        if isinstance(value, dict):
            out.update(flat_fields(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def field_overrides(*, env: str | None = None, algorithm: str | None = None,
                    algorithm_params: dict[str, Any] | None = None, strategy_params: dict[str, Any] | None = None,
                    buffer_size: Any = None, budget: tuple[str, Any] | None = None,
                    seed: Any = None) -> dict[str, Any]:
    """The override that the CLI's flags and the dashboard form's fields stand for; a None
    leaves that field as the preset has it. ``algorithm_params``: fields of ``agent`` that the
    algorithm reads (td3's ``policy_delay``, say). ``budget``: ("steps" or "episodes", its
    value), which drops the other budget."""
    out: dict[str, Any] = {}
    if env is not None:
        out["env"] = {"id": env}
    agent = {**({"algorithm": algorithm} if algorithm is not None else {}), **(algorithm_params or {})}
    if agent:
        out["agent"] = agent
    buffer: dict[str, Any] = {}
    if buffer_size is not None:
        buffer["size"] = buffer_size
    if strategy_params:
        buffer["strategy"] = dict(strategy_params)
    if buffer:
        out["buffer"] = buffer
    train: dict[str, Any] = {}
    if budget is not None:
        kind, value = budget
        train = {kind: value, ("episodes" if kind == "steps" else "steps"): None}
    if seed is not None:
        train["seed"] = seed
    if train:
        out["train"] = train
    return out


def parse_set(assignment: str) -> dict[str, Any]:
    """``agent.noise.sigma=0.2`` -> ``{"agent": {"noise": {"sigma": 0.2}}}``."""
    path, sep, raw = assignment.partition("=")
    keys = [k.strip() for k in path.split(".")]
    if not sep or not all(keys):
        raise PresetError(f"--set {assignment!r}: expected dotted.field=value, e.g. agent.tau=0.01")
    value: Any = parse_value(raw)
    for key in reversed(keys):
        value = {key: value}
    return value


def parse_value(raw: str) -> Any:
    """``1_000``, ``0.5``, ``true``, ``[64, 64]`` as TOML reads them; anything else as the text
    itself, so the model's message names what was typed."""
    try:
        return tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        return raw.strip()


def _clean_loc(loc: tuple) -> tuple:
    """Drop the tag pydantic inserts after a discriminated union, as in strategy.softmax.beta."""
    return tuple(p for i, p in enumerate(loc) if not (i and loc[i - 1] == "strategy" and p in strategies.kinds()))


def _field_names(loc: tuple) -> list[str]:
    """The valid field names of the model that holds the field at ``loc`` (for 'did you mean')."""
    model: type[BaseModel] | None = RunConfig
    for i, key in enumerate(loc[:-1]):
        if key == "strategy" and i + 1 < len(loc) - 1 and loc[i + 1] in strategies.kinds():
            model = strategies.get(loc[i + 1])
            break
        field = model.model_fields.get(str(key))
        annotation = field.annotation if field else None
        if not (isinstance(annotation, type) and issubclass(annotation, BaseModel)):
            return []
        model = annotation
    return list(model.model_fields)


def describe_errors(exc: ValidationError) -> list[str]:
    """One line per error: ``field.path: rule (got value)``, with a suggestion for typos."""
    lines = []
    for err in exc.errors(include_url=False):
        loc = tuple(err["loc"])
        message = err["msg"]
        if err["type"] == "extra_forbidden":
            names = _field_names(loc)
            close = difflib.get_close_matches(str(loc[-1]), names, n=1)
            tag = next((loc[i + 1] for i, p in enumerate(loc[:-2]) if p == "strategy"), None)
            message = "unknown field" + (f" for strategy {tag!r}" if tag in strategies.kinds() else "")
            message += f"; did you mean {close[0]!r}?" if close else ""
            if names:
                message += f" (valid: {', '.join(names)})"
        elif err["type"] == "value_error":
            message = message.removeprefix("Value error, ")
        elif not isinstance(err.get("input"), (dict, type(None))):
            message += f" (got {err['input']!r})"
        path = ".".join(str(p) for p in _clean_loc(loc))
        lines.append(f"{path or '(config)'}: {message}")
    return lines


def config_to_toml(config: RunConfig) -> str:
    """A preset file holding the whole config; ``builder.build_config(path)`` reads it back equal."""
    import tomli_w

    return tomli_w.dumps(config.model_dump(mode="json", exclude_none=True))
