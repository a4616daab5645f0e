"""The Textual dashboard: ``make_app`` builds it (the CLI and the tests use the same factory)."""
