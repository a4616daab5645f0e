"""The configure form: a preset picker that fills it, live validation, Start, Save as preset."""

from __future__ import annotations

from typing import Any

from pydantic import ValidationError
from rich.text import Text
from textual import on
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, VerticalScroll
from textual.screen import Screen
from textual.suggester import SuggestFromList
from textual.widgets import Button, Footer, Input, Label, Select, Static

from app.tui.form import (ALGORITHMS, BUDGET_KINDS, DEFAULT_ALGORITHM, FormResult, FormValues, algorithm_fields,
                          algorithm_param_names, param_names, strategy_fields, validate, values_from_config)
from ddpg import strategies
from ddpg.configuration.builder import build_config
from ddpg.configuration.models import RunConfig
from ddpg.configuration.presets import PresetError, describe_errors, load_preset, preset_names
from ddpg.envs.make import continuous_env_ids
from ddpg.run.preflight import PreflightError, preflight

# form field -> (label, placeholder); a strategy's or an algorithm's parameter fields come from its model
TEXT_FIELDS = {
    "env": ("Environment", "any continuous-action gymnasium id"),
    "buffer_size": ("Buffer size", "transitions"),
    "budget": ("Budget", "how many"),
    "seed": ("Seed", "0"),
    "extra": ("More", "dotted.field=value …, e.g. agent.tau=0.01 agent.hidden=[64, 64]"),
}
NO_PRESET = "(defaults)"


class ConfigureScreen(Screen):
    DEFAULT_CSS = """
    ConfigureScreen .field-default {
        width: auto;
        padding-left: 1;
        color: $text-muted;
    }
    """
    BINDINGS = [
        Binding("ctrl+s", "start", "Start"),
        Binding("ctrl+e", "save_preset", "Save preset"),
        Binding("ctrl+r", "app.show_runs", "Runs"),
        Binding("escape", "app.back", "Back"),
        Binding("ctrl+q", "app.quit", "Quit"),
    ]

    def __init__(self, *, preset: str | None = None, config: RunConfig | None = None):
        """Fill the form from ``preset`` (its TOML is the base), or from the ``config`` of an
        earlier run, or with the defaults."""
        super().__init__()
        self.initial_preset = preset
        self.initial_config = config
        self.base: dict[str, Any] = {}
        self.result = FormResult(None, {"form": ["not validated yet"]})
        self._filling = False

    # -- layout --------------------------------------------------------------------------------
    def _row(self, name: str, *widgets) -> Horizontal:
        label = TEXT_FIELDS.get(name, (name.title(), ""))[0]
        return Horizontal(Label(label, classes="field-label"), *widgets, id=f"row-{name}", classes="field-row")

    def _param_rows(self, names) -> ComposeResult:
        """A row per parameter, its label, hint and default filled in once its owner is selected."""
        for name in names:
            yield self._row(name, Input(id=name, compact=True), Static(id=f"{name}-default", classes="field-default"))
            yield Static(id=f"{name}-error", classes="field-error")

    def _input(self, name: str, **kw) -> Input:
        return Input(id=name, placeholder=TEXT_FIELDS[name][1], compact=True, **kw)

    def compose(self) -> ComposeResult:
        env_ids = continuous_env_ids()
        with VerticalScroll(id="form"):
            yield Static("New run", id="form-title")
            presets = [(name, name) for name in preset_names()]
            yield self._row("preset", Select(presets, id="preset", prompt=NO_PRESET, compact=True))
            yield Static(id="preset-description", classes="hint")
            yield self._row("env", self._input("env", suggester=SuggestFromList(env_ids, case_sensitive=False)),
                            Select([(e, e) for e in env_ids], id="env-list", prompt="list", compact=True))
            yield Static(id="env-error", classes="field-error")
            yield self._row("algorithm", Select([(a, a) for a in ALGORITHMS], id="algorithm", allow_blank=False,
                                                value=DEFAULT_ALGORITHM, compact=True))
            yield from self._param_rows(algorithm_param_names())
            yield self._row("strategy", Select([(k, k) for k in strategies.kinds()], id="strategy",
                                               allow_blank=False, value=strategies.DEFAULT_KIND, compact=True))
            yield from self._param_rows(param_names())
            yield self._row("buffer_size", self._input("buffer_size"))
            yield Static(id="buffer_size-error", classes="field-error")
            yield self._row("budget", Select([(k, k) for k in BUDGET_KINDS], id="budget_kind",
                                             allow_blank=False, value="steps", compact=True),
                            self._input("budget"))
            yield Static(id="budget-error", classes="field-error")
            for name in ("seed", "extra"):
                yield self._row(name, self._input(name))
                yield Static(id=f"{name}-error", classes="field-error")
            with Horizontal(id="buttons"):
                yield Button("Start", id="start", variant="success", compact=True, disabled=True)
                yield Button("Save as preset", id="save", compact=True, disabled=True)
                yield Static(id="form-state")
            yield Static(id="preflight-error", classes="field-error")
        yield Footer(show_command_palette=False)

    def on_mount(self) -> None:
        if self.initial_config is not None:
            self.base = self.initial_config.model_dump(mode="json", exclude_none=True)
            self.fill(values_from_config(self.initial_config))
        elif self.initial_preset is not None and self.initial_preset in preset_names():
            self.query_one("#preset", Select).value = self.initial_preset  # fills via on_preset_changed
        else:
            self.fill(values_from_config(RunConfig()))
        self.query_one("#preset", Select).focus()

    # -- the form's values ---------------------------------------------------------------------
    def values(self) -> FormValues:
        get = lambda name: self.query_one(f"#{name}", Input).value  # noqa: E731
        algorithm = str(self.query_one("#algorithm", Select).value)
        strategy = str(self.query_one("#strategy", Select).value)
        budget_kind = self.query_one("#budget_kind", Select).value
        return FormValues(
            env=get("env"), algorithm=algorithm,
            algorithm_params={p.name: get(p.name) for p in algorithm_fields(algorithm)},
            strategy=strategy, params={p.name: get(p.name) for p in strategy_fields(strategy)},
            buffer_size=get("buffer_size"), budget_kind=str(budget_kind), budget=get("budget"),
            seed=get("seed"), extra=get("extra"),
        )

    def fill(self, values: FormValues) -> None:
        self._filling = True
        try:
            for name in TEXT_FIELDS:
                self.query_one(f"#{name}", Input).value = getattr(values, name)
            for name in param_names():
                self.query_one(f"#{name}", Input).value = values.params.get(name, "")
            for name in algorithm_param_names():
                self.query_one(f"#{name}", Input).value = values.algorithm_params.get(name, "")
            self.query_one("#algorithm", Select).value = values.algorithm
            self.query_one("#strategy", Select).value = values.strategy
            self.query_one("#budget_kind", Select).value = values.budget_kind
        finally:
            self._filling = False
        self.revalidate()

    def revalidate(self) -> None:
        values = self.values()
        self.result = validate(self.base, values)
        self._show_param_fields(strategy_fields(values.strategy), param_names())
        self._show_param_fields(algorithm_fields(values.algorithm), algorithm_param_names())
        self.query_one("#preflight-error", Static).display = False  # until the next Start
        for name in (*TEXT_FIELDS, *param_names(), *algorithm_param_names()):
            messages = self.result.errors.get(name, [])
            widget = self.query_one(f"#{name}", Input)
            widget.set_class(bool(messages), "-invalid")
            error = self.query_one(f"#{name}-error", Static)
            error.display = bool(messages) and self.query_one(f"#row-{name}").display
            error.update(Text("\n".join(messages)))
        strategy_errors = self.result.errors.get("strategy", [])
        if strategy_errors:  # e.g. a preset whose strategy section is broken
            self.query_one("#extra-error", Static).update(Text("\n".join(strategy_errors)))
            self.query_one("#extra-error", Static).display = True
        valid = self.result.valid
        self.query_one("#start", Button).disabled = not valid
        self.query_one("#save", Button).disabled = not valid
        count = sum(len(v) for v in self.result.errors.values())
        state = self.query_one("#form-state", Static)
        state.update("ready" if valid else f"{count} problem{'s' * (count != 1)} to fix")
        state.set_class(not valid, "-invalid")
        self.refresh_bindings()

    def _show_param_fields(self, selected, names: list[str]) -> None:
        """Of the parameter rows ``names``, the ``selected`` strategy's or algorithm's, with its
        labels, hints and defaults."""
        shown = {p.name: p for p in selected}
        for name in names:
            row = self.query_one(f"#row-{name}")
            row.display = name in shown
            if name in shown:
                param = shown[name]
                row.query_one(Label).update(param.label)
                self.query_one(f"#{name}", Input).placeholder = param.hint
                self.query_one(f"#{name}-default", Static).update(f"default {param.default}" if param.default else "")

    # -- events --------------------------------------------------------------------------------
    @on(Input.Changed)
    def _input_changed(self) -> None:
        if not self._filling:
            self.revalidate()

    @on(Input.Submitted)
    def _next_field(self) -> None:
        self.focus_next()

    @on(Select.Changed, "#algorithm, #strategy, #budget_kind")
    def _select_changed(self) -> None:
        if not self._filling:
            self.revalidate()

    @on(Select.Changed, "#env-list")
    def _env_picked(self, event: Select.Changed) -> None:
        if event.value is not Select.NULL:
            self.query_one("#env", Input).value = str(event.value)

    @on(Select.Changed, "#preset")
    def _preset_changed(self, event: Select.Changed) -> None:
        description = self.query_one("#preset-description", Static)
        if event.value is Select.NULL:
            self.base = {}
            description.update("")
            self.fill(values_from_config(RunConfig()))
            return
        name = str(event.value)
        try:
            self.base = load_preset(name)
        except PresetError as exc:
            self.base = {}
            description.update(Text(str(exc)))
            return
        description.update(Text(str(self.base.get("description", ""))))
        try:
            self.fill(values_from_config(build_config(name)))
        except ValidationError as exc:  # a broken preset: show why, keep what the form had
            description.update(Text(f"preset {name!r} is invalid: " + "; ".join(describe_errors(exc))))
            self.revalidate()

    @on(Button.Pressed, "#start")
    def _start_pressed(self) -> None:
        self.action_start()

    @on(Button.Pressed, "#save")
    def _save_pressed(self) -> None:
        self.action_save_preset()

    def check_action(self, action: str, parameters) -> bool | None:
        if action in ("start", "save_preset"):
            return True if self.result.valid else None
        return True

    def action_start(self) -> None:
        if not self.result.valid:
            return
        try:
            preflight(self.result.config)
        except PreflightError as exc:  # the CLI refuses the same config with these lines
            error = self.query_one("#preflight-error", Static)
            error.update(Text("cannot start: " + "\n".join(exc.lines)))
            error.display = True
            return
        self.app.start_run(self.result.config, replace_screen=self)

    def action_save_preset(self) -> None:
        if not self.result.valid:
            return
        from app.tui.screens.save_preset import SavePresetScreen

        preset = self.query_one("#preset", Select).value
        default = f"{preset}-custom.toml" if preset is not Select.NULL else "my-preset.toml"
        self.app.push_screen(SavePresetScreen(self.result.config, default))
