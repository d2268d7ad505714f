"""granq: the Python client of granqd (docs/python.md).

    import granq
    client = granq.Client()                       # GRANQ_SERVER, GRANQ_TOKEN, GRANQ_TLS_CA
    run = client.submit("deploy/specs/default.json")
    run.wait(progress=True)
    df = run.telemetry()                          # pandas DataFrame, typed columns
    df.plot(x="time", y="temperature", logx=True, logy=True)
"""

from granq.client import Client, Run, Study, StudyResults
from granq.errors import (FailedPrecondition, GranqError, InvalidArgument, NotFound,
                          PermissionDenied, ResourceExhausted, Unavailable)

__all__ = [
    "Client", "Run", "Study", "StudyResults", "GranqError", "InvalidArgument", "NotFound", "PermissionDenied",
    "ResourceExhausted", "FailedPrecondition", "Unavailable",
]
