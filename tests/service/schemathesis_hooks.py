"""Schemathesis hooks (``schemathesis.toml``'s ``hooks``): an Arrow IPC body is sent as the bytes
generated for its ``binary`` schema. No schema says what an Arrow stream holds, so those bytes
are refused as malformed (400, a problem), which the configuration expects for that operation;
tests/service/test_pose_errors.py sends real tables."""

import schemathesis

schemathesis.serializer.alias("application/vnd.apache.arrow.stream", "application/octet-stream")
