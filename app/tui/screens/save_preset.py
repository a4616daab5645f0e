"""Save the form's config as a TOML preset that ``ddpg-tui run --preset PATH`` reads."""

from __future__ import annotations

from pathlib import Path

from rich.text import Text
from textual import on
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.screen import ModalScreen
from textual.widgets import Button, Input, Label, Static

from app.tui.form import save_preset
from ddpg.configuration.models import RunConfig


class SavePresetScreen(ModalScreen[Path | None]):
    BINDINGS = [Binding("escape", "cancel", "Cancel")]

    def __init__(self, config: RunConfig, default_path: str):
        super().__init__()
        self.config = config
        self.default_path = default_path
        self._confirm_overwrite: Path | None = None

    def compose(self) -> ComposeResult:
        with Vertical(id="dialog"):
            yield Label("Save as preset", classes="dialog-title")
            yield Static("A TOML file; run it with: ddpg-tui run --preset PATH", classes="hint")
            yield Input(self.default_path, id="path", compact=True)
            yield Static(id="save-message")
            with Horizontal(classes="dialog-buttons"):
                yield Button("Save", id="save", variant="primary", compact=True)
                yield Button("Cancel", id="cancel", compact=True)

    def on_mount(self) -> None:
        self.query_one("#path", Input).focus()

    @on(Input.Changed)
    def _path_changed(self) -> None:
        self._confirm_overwrite = None
        self.query_one("#save-message", Static).update("")

    @on(Input.Submitted)
    @on(Button.Pressed, "#save")
    def _save(self) -> None:
        raw = self.query_one("#path", Input).value.strip()
        message = self.query_one("#save-message", Static)
        if not raw:
            message.update("enter a file name")
            return
        path = Path(raw).expanduser()
        if path.suffix != ".toml":
            path = path.with_name(path.name + ".toml")
        if path.exists() and self._confirm_overwrite != path:
            self._confirm_overwrite = path
            message.update(Text(f"{path} exists: Save again to overwrite it"))
            return
        try:
            saved = save_preset(self.config, path)
        except OSError as exc:
            message.update(Text(f"cannot write {path}: {exc.strerror or exc}"))
            return
        self.app.notify(f"saved preset {saved}", timeout=5)
        self.dismiss(saved)

    @on(Button.Pressed, "#cancel")
    def action_cancel(self) -> None:
        self.dismiss(None)
