"""Share links: a tab's world frozen under a short random token, so that whoever opens
the link gets their own copy of it (a fork: a new session on that world). Kept in
memory, bounded (the oldest link is dropped first); a link lasts until the server
restarts. No web here."""

from __future__ import annotations

import secrets
import threading
from collections import OrderedDict

from planner.contract.scenario import Scenario

MAX_SHARES = 500


class ShareError(LookupError):
    pass


class Shares:
    def __init__(self, max_shares: int = MAX_SHARES):
        self.max_shares = max_shares
        self._worlds: OrderedDict[str, Scenario] = OrderedDict()
        self._lock = threading.Lock()

    def put(self, scenario: Scenario) -> str:
        """A new token for this world (the world as it is now)."""
        token = secrets.token_urlsafe(6)
        with self._lock:
            self._worlds[token] = scenario
            while len(self._worlds) > self.max_shares:
                self._worlds.popitem(last=False)
        return token

    def get(self, token: str) -> Scenario:
        with self._lock:
            sc = self._worlds.get(token)
        if sc is None:
            raise ShareError("share: this share link is unknown or has expired (links "
                             "last until the server restarts); ask for a new one")
        return sc
