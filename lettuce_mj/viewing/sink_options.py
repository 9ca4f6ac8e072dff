"""The ``--rerun`` and ``--rerun-bind`` options' help and defaults, importable without rerun."""

SINK_HELP = (
    "Rerun output: save:PATH.rrd (a file), spawn (a native viewer) or serve[:PORT] (gRPC + web "
    "viewer on PORT, default 9090)."
)
BIND_HELP = "Address serve listens on: 127.0.0.1 (this machine only) or 0.0.0.0 (every interface)."
WEB_VIEWER_PORT = 9090
LOOPBACK = "127.0.0.1"
