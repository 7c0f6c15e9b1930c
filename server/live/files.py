"""The World tab's files: a world loaded (bundled, new, uploaded, imported), saved, or
sent to the REST API as a batch job."""

from __future__ import annotations

from typing import Any

from planner.contract.scenario import ScenarioError

# The view (server/live/view.py) owns this, so it is typed here by name only.
ClientView = Any


class WorldFiles:
    def __init__(self, view: ClientView):
        self.view = view

    def after_load(self) -> None:
        v = self.view
        v.state.selected = None
        v.editor.tool.cancel()
        fr = v.frame()
        v.panel.show_selection()
        v.panel.sync_inputs(fr)
        v.camera.set()

    def upload(self, name: str, content: bytes) -> None:
        v = self.view
        try:
            sc = v.session.load_text(content)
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
        text = v.session.dumps()
        name = v.scenario.name or "scenario"
        v.client.send_file_download(f"{name}.json", text.encode("utf-8"),
                                    save_immediately=True)

    def send_job(self) -> None:
        """Queue this world with this tab's planners as a REST batch job, in-process."""
        v = self.view
        live, md = v.live, v.panel.rest_md
        if live.submit_job is None:
            md.content = "No REST API in this process."
            return
        try:
            job = live.submit_job(v.session.job_request())
        except Exception as exc:  # a refusal of the job service, shown in words
            detail = getattr(exc, "detail", None) or str(exc)
            md.content = f"The REST API refused the job: {detail}"[:400]
            return
        jid = job["id"]
        url = f"{live.rest_url or ''}/api/jobs/{jid}"
        md.content = f"Job **{jid}** queued: [{url}]({url})"
