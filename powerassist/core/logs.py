"""MCAP logs of simulated runs, with JSON-schema channels that Foxglove plots directly.

Each channel carries JSON messages of named numeric fields (one JSON schema per channel), so
Foxglove's Plot panel shows ``/arm0/end_effector.err`` and the like without a custom decoder.

:class:`McapLog` closes the file validly even when the run fails: use it as a context manager
(``with McapLog(path) as log: ...``); whatever was logged before an exception is readable.
:func:`read_mcap` returns the logs as numpy arrays.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap.writer import Writer


class McapLog:
    """Write named-field messages to an MCAP file.

    Parameters
    ----------
    path : path-like
        The ``.mcap`` file (parent folders are created).
    """

    def __init__(self, path):
        self.path = Path(path)
        self._fh = None
        self._writer = None
        self._channels: dict[str, tuple[int, tuple[str, ...]]] = {}
        self.count = 0

    def __enter__(self) -> McapLog:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, "wb")
        self._writer = Writer(self._fh)
        self._writer.start(profile="", library="powerassist")
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Finish the file (summary and footer) and close it; safe to call twice."""
        if self._writer is not None:
            self._writer.finish()
            self._writer = None
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def channel(self, topic: str, fields, units: dict | None = None) -> None:
        """Declare ``topic`` with numeric ``fields`` (a JSON-schema object of numbers)."""
        if self._writer is None:
            raise RuntimeError(f"McapLog {self.path}: not open (use it as a context manager)")
        fields = tuple(fields)
        props = {
            f: {"type": "number", **({"description": units[f]} if units and f in units else {})}
            for f in fields
        }
        schema = {"type": "object", "properties": props, "required": list(fields)}
        sid = self._writer.register_schema(
            name=topic.strip("/").replace("/", "."),
            encoding="jsonschema",
            data=json.dumps(schema).encode(),
        )
        cid = self._writer.register_channel(topic=topic, message_encoding="json", schema_id=sid)
        self._channels[topic] = (cid, fields)

    def write(self, topic: str, t: float, values) -> None:
        """One message on ``topic`` at simulation time ``t`` (s) with ``values`` in field order."""
        cid, fields = self._channels[topic]
        vals = [float(v) for v in np.ravel(values)]
        if len(vals) != len(fields):
            raise ValueError(f"McapLog: {topic} has fields {fields}; got {len(vals)} values")
        ns = round(t * 1e9)
        msg = json.dumps(
            {f: (v if np.isfinite(v) else None) for f, v in zip(fields, vals, strict=True)}
        ).encode()
        self._writer.add_message(channel_id=cid, log_time=ns, publish_time=ns, data=msg)
        self.count += 1


def read_mcap(path) -> dict[str, dict[str, np.ndarray]]:
    """Read a log: ``{topic: {"time": seconds, field: values, ...}}`` as numpy arrays."""
    out: dict[str, dict[str, list]] = {}
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        for _schema, channel, message in reader.iter_messages():
            rec = json.loads(message.data)
            d = out.setdefault(channel.topic, {"time": []})
            d["time"].append(message.log_time * 1e-9)
            for k, v in rec.items():
                d.setdefault(k, []).append(np.nan if v is None else v)
    return {t: {k: np.asarray(v, dtype=float) for k, v in d.items()} for t, d in out.items()}
