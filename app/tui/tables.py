"""What the dashboard's DataTables share: the styles of run statuses, the row under the cursor."""

from __future__ import annotations

from textual.widgets import DataTable

STATUS_STYLES = {"running": "bold", "finished": "", "interrupted": "italic", "failed": "bold reverse"}


def cursor_key(table: DataTable) -> str | None:
    """The row key under the cursor, None for an empty table."""
    if not table.row_count:
        return None
    return table.coordinate_to_cell_key(table.cursor_coordinate).row_key.value
