"""Schemathesis hooks for skyhook's contract run (issue 13 item 7; see docs/RELIABILITY.md).

The built-in `positive_data_acceptance` check counts any 4xx to a schema-valid request as a
failure. skyhook answers three of them on purpose, and the run counts them as answers:
- 404 for an id that does not exist (the schema cannot list the ids),
- 409 when the request conflicts with what is flying (one mission at a time, a hold to resume),
- 422 with code `infeasible`: the values are within every bound the schema states, but no
  payload can take the pose (an attachment point outside the workspace) or no configuration
  holds it (the planner's answer, naming the waypoint).
Every other 4xx to a schema-valid request (a 422 `invalid` above all: a bound the server enforces
that the document does not state) is still a failure. Run with `--exclude-checks
positive_data_acceptance`, so that this check replaces the built-in one.
"""

import json

import schemathesis

# What a schema-valid request may be answered with, besides `infeasible`.
ACCEPTED = {401, 404, 409, 429}


def _error_code(response):
    try:
        return json.loads(response.content)["error"]["code"]
    except (ValueError, KeyError, TypeError):
        return None


@schemathesis.check
def valid_requests_are_answered(ctx, response, case):
    """A schema-valid request gets 2xx/3xx, 401, 404, 409, 429, 5xx (the 5xx check judges those)
    or a 422 `infeasible`; anything else means the document allows what the server refuses."""
    meta = case.meta
    if meta is None or not meta.generation.mode.is_positive:
        return None
    status = response.status_code
    if status < 400 or status >= 500 or status in ACCEPTED:
        return None
    if status == 422 and _error_code(response) == "infeasible":
        return None
    raise AssertionError(
        f"schema-valid request refused with {status}: {response.content[:300]!r}"
    )
