"""The configure form: live validation by the config model, presets, Save as preset, Start."""

from __future__ import annotations

from textual.widgets import Button, Input, Label, Select
from tui_helpers import run_async, wait_for

from app.tui.app import make_app
from app.tui.screens.configure import ConfigureScreen
from app.tui.screens.live import LiveScreen
from ddpg.configuration.builder import build_config


def field_error(screen, name: str) -> str:
    return str(screen.query_one(f"#{name}-error").render()) if screen.query_one(f"#{name}-error").display else ""


def test_an_invalid_beta_marks_the_field_and_disables_start(runs_dir):
    async def scenario():
        app = make_app(runs_dir)
        async with app.run_test(size=(80, 24)) as pilot:
            form = app.screen
            assert isinstance(form, ConfigureScreen)
            start = form.query_one("#start", Button)
            assert not start.disabled  # the defaults are a valid run
            assert not form.query_one("#row-beta").display  # β belongs to softmax only

            form.query_one("#strategy", Select).value = "softmax"
            await pilot.pause()
            assert form.query_one("#row-beta").display
            beta = form.query_one("#beta", Input)
            beta.focus()
            beta.value = ""
            await pilot.press("0")
            await pilot.pause()
            assert beta.has_class("-invalid")
            assert "buffer.strategy.beta: Input should be greater than 0" in field_error(form, "beta")
            assert start.disabled and form.query_one("#save", Button).disabled
            await pilot.press("ctrl+s")  # the binding is refused too
            assert app.screen is form

            await pilot.press("backspace", *"0.5")
            await pilot.pause()
            assert not beta.has_class("-invalid") and field_error(form, "beta") == ""
            assert not start.disabled
            assert form.result.config.buffer.strategy.beta == 0.5

    run_async(scenario())


def test_every_kind_of_bad_input_lands_on_its_field(runs_dir):
    async def scenario():
        app = make_app(runs_dir)
        async with app.run_test(size=(100, 40)) as pilot:
            form = app.screen
            cases = {
                "env": ("CartPole-v1", "DDPG needs a bounded continuous"),
                "buffer_size": ("lots", "buffer.size"),
                "budget": ("0", "train.steps"),
                "seed": ("-1", "train.seed"),
                "extra": ("agent.taux=0.1", "did you mean 'tau'"),
            }
            for name, (bad, expected) in cases.items():
                field = form.query_one(f"#{name}", Input)
                good = field.value
                field.value = bad
                await pilot.pause()
                assert field.has_class("-invalid"), name
                assert expected in field_error(form, name), (name, field_error(form, name))
                assert form.query_one("#start", Button).disabled
                field.value = good
                await pilot.pause()
                assert not form.query_one("#start", Button).disabled, name

    run_async(scenario())


def test_the_preset_picker_fills_the_form_and_save_writes_a_preset_run_reads(runs_dir, tmp_path):
    async def scenario():
        app = make_app(runs_dir)
        async with app.run_test(size=(100, 40)) as pilot:
            form = app.screen
            form.query_one("#preset", Select).value = "bipedal-stratified"
            await pilot.pause()
            expected = build_config("bipedal-stratified")
            assert form.query_one("#env", Input).value == "BipedalWalker-v3"
            assert form.query_one("#strategy", Select).value == "stratified"
            assert float(form.query_one("#x", Input).value) == expected.buffer.strategy.x
            assert int(form.query_one("#budget", Input).value) == expected.train.steps
            assert form.result.config == expected

            form.query_one("#budget", Input).value = "5000"
            form.query_one("#extra", Input).value = "agent.tau=0.01 agent.hidden=[64, 64]"
            await pilot.pause()
            wanted = form.result.config
            assert wanted.agent.hidden == [64, 64] and wanted.train.steps == 5000

            await pilot.press("ctrl+e")
            await pilot.pause()
            path = tmp_path / "mine.toml"
            field = app.screen.query_one("#path", Input)
            field.value = str(path)
            await pilot.press("enter")
            await pilot.pause()
            assert app.screen is form
        assert build_config(str(path)) == wanted  # what `ddpg-tui run --preset PATH` builds

    run_async(scenario())


def test_start_opens_the_live_view_of_a_new_run(runs_dir):
    async def scenario():
        app = make_app(runs_dir, target=_idle_child)
        async with app.run_test(size=(80, 24)) as pilot:
            form = app.screen
            form.query_one("#budget", Input).value = "1234"
            await pilot.pause()
            await pilot.press("ctrl+s")
            await pilot.pause()
            assert isinstance(app.screen, LiveScreen)
            assert app.screen.history.config.train.steps == 1234
            assert app.store.get_run(app.screen.run_id).status == "running"
            app.live_runs[app.screen.run_id].process.kill()

    run_async(scenario())


def _idle_child(config_json, events, running, stop, *rest):
    """A stand-in child that trains nothing (the form test needs no torch)."""
    import time

    time.sleep(30)


def test_start_runs_the_clis_preflight_and_shows_why_it_cannot_start(runs_dir, monkeypatch):
    monkeypatch.setattr("ddpg.run.resources.available_bytes", lambda: 2**30)

    async def scenario():
        app = make_app(runs_dir, target=_idle_child)
        async with app.run_test(size=(100, 40)) as pilot:
            form = app.screen
            form.query_one("#buffer_size", Input).value = "100000000"
            await pilot.pause()
            assert form.result.valid
            await pilot.press("ctrl+s")
            await pilot.pause()
            assert app.screen is form and not app.live_runs
            message = field_error(form, "preflight")
            assert message.startswith("cannot start: buffer.size: 100,000,000 transitions of Pendulum-v1 need")
            form.query_one("#buffer_size", Input).value = "1000"  # editing the form clears it
            await pilot.pause()
            assert field_error(form, "preflight") == ""

    run_async(scenario())


def test_keys_typed_right_after_tab_land_in_the_field_tab_moved_to(runs_dir):
    """Typing ahead of the app (a paste, a busy machine) must not beat Tab to the next field."""
    from textual import events

    async def scenario():
        app = make_app(runs_dir)
        async with app.run_test(size=(100, 40)) as pilot:
            form = app.screen
            budget, seed = form.query_one("#budget", Input), form.query_one("#seed", Input)
            budget.focus()
            await pilot.pause()
            seed.value = ""
            # Posted in one go, as a terminal delivers them: the app sees every key before any
            # widget has handled the first.
            app.post_message(events.Key("tab", None))
            for digit in "42":
                app.post_message(events.Key(digit, digit))
            await pilot.pause()
            return budget.value, seed.value, app.focused

    budget_value, seed_value, focused = run_async(scenario())
    assert seed_value == "42" and "42" not in budget_value
    assert focused.id == "seed"


def test_td3_shows_its_fields_each_with_its_own_errors_and_ddpg_hides_them(runs_dir):
    td3_fields = ("policy_noise", "noise_clip", "policy_delay")

    async def scenario():
        app = make_app(runs_dir)
        async with app.run_test(size=(100, 40)) as pilot:
            form = app.screen
            start = form.query_one("#start", Button)
            assert form.query_one("#algorithm", Select).value == "ddpg"
            assert not any(form.query_one(f"#row-{name}").display for name in td3_fields)

            form.query_one("#algorithm", Select).value = "td3"
            await wait_for(pilot, lambda: form.query_one("#row-policy_delay").display, what="the TD3 fields")
            assert all(form.query_one(f"#row-{name}").display for name in td3_fields)
            labels = [str(form.query_one(f"#row-{name}").query_one(Label).render()) for name in td3_fields]
            assert labels == ["Policy noise", "Noise clip", "Policy delay"]
            defaults = [str(form.query_one(f"#{name}-default").render()) for name in td3_fields]
            assert defaults == ["default 0.2", "default 0.5", "default 2"]

            delay = form.query_one("#policy_delay", Input)
            delay.focus()
            delay.value = ""
            await pilot.press("0")
            await wait_for(pilot, lambda: "policy_delay" in form.result.errors, what="the bad policy delay")
            assert start.disabled
            assert delay.has_class("-invalid")
            assert "agent.policy_delay: Input should be greater than or equal to 1" in field_error(form, "policy_delay")
            assert field_error(form, "policy_noise") == field_error(form, "extra") == ""

            form.query_one("#policy_noise", Input).value = "0.3"
            await pilot.press("backspace", "3")
            await wait_for(pilot, lambda: form.result.valid and form.result.config.agent.policy_delay == 3,
                           what="the fixed policy delay")
            assert not start.disabled
            assert not delay.has_class("-invalid") and field_error(form, "policy_delay") == ""
            agent = form.result.config.agent
            assert (agent.algorithm, agent.policy_noise, agent.noise_clip, agent.policy_delay) == ("td3", 0.3, 0.5, 3)

            form.query_one("#algorithm", Select).value = "ddpg"
            await wait_for(pilot, lambda: not form.query_one("#row-policy_delay").display, what="ddpg's form")
            assert not any(form.query_one(f"#row-{name}").display for name in td3_fields)
            assert form.result.config.agent.algorithm == "ddpg"
            assert form.result.config.agent.policy_delay == 2  # a hidden field sets nothing

    run_async(scenario())


def test_a_td3_runs_config_fills_the_algorithm_and_its_fields(runs_dir):
    config = build_config("pendulum-softmax", {"agent": {"algorithm": "td3", "policy_delay": 5, "noise_clip": 0.25}})

    async def scenario():
        app = make_app(runs_dir)
        async with app.run_test(size=(100, 40)) as pilot:
            await app.push_screen(ConfigureScreen(config=config))
            form = app.screen
            await wait_for(pilot, lambda: form.result.valid, what="the filled form")
            assert form.query_one("#algorithm", Select).value == "td3"
            assert form.query_one("#row-policy_delay").display
            assert (form.query_one("#policy_delay", Input).value, form.query_one("#noise_clip", Input).value) == (
                "5", "0.25")
            assert form.result.config == config

    run_async(scenario())
