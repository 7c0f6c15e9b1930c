"""The REST fixtures of tests/api, for the tests of the optional additions over HTTP."""

from tests.api.conftest import client, data_dir, settings  # noqa: F401
