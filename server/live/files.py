"""The World tab's files: a world loaded (bundled, new, uploaded, imported), saved, or
sent to the REST API as a batch job."""

from __future__ import annotations

from typing import Any

from planner.contract.scenario import ScenarioError
from server.live import rest_jobs

# The view (server/live/view.py) owns this, so it is typed here by name only.
ClientView = Any


class WorldFiles:
    def __init__(self, view: ClientView):
        self.view = view

    def after_load(self) -> None:
        v = self.view
        v.state.selected = v.state.probe = None
        v.state.changed()
        v.editor.tool.cancel()
        fr = v.frame()
        v.panel.show_selection()
        v.panel.sync_inputs(fr)
        v.camera.set()

    def upload(self, name: str, content: bytes) -> None:
        v = self.view
        try:
            sc = v.session.world.load_text(content)
        except ScenarioError as exc:
            reasons = "\n".join(f"- `{e}`" for e in exc.errors[:12])
            v.notices.notify(f"Upload refused: {name}", "The file is not a valid scenario; "
                             f"the current world is kept.\n{reasons}", "red", auto_close=None)
            v.panel.rest_md.content = f"**Upload refused ({name}):**\n{reasons}"
            return
        v.panel.rest_md.content = ""
        self.after_load()
        v.notices.notify("Loaded", f"{name}: {sc.name}", "green")

    def download(self) -> None:
        v = self.view
        text = v.session.world.dumps()
        name = v.scenario.name or "scenario"
        v.client.send_file_download(f"{name}.json", text.encode("utf-8"),
                                    save_immediately=True)

    def send_job(self) -> None:
        """Queue this world with this tab's planners as a REST batch job, in-process, and
        show its status until it ends (server/live/rest_jobs.py)."""
        rest_jobs.send(self.view)
