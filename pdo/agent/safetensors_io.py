"""Saved agents on disk: learner checkpoints and exported archive elites, as safetensors files.

A file is the agent's learner state (``learner/state.py``: ``{name: ndarray}``) as safetensors
tensors, and a ``__metadata__`` string map saying what the agent is, so that any safetensors
reader (``safetensors.safe_open(path, "np")``, other languages) can open it. The wire keeps
msgpack (``pdo/wire/codec.py``). Metadata, every value a string, as the format requires:

    format, format_version   "pdo-agent", "1"
    kind                     "checkpoint" (a learner's own file) or "elite" (exported from an archive)
    run_id, method, algo, env_id, config   from the run's config; ``config`` is the resolved run config
                             as YAML, so that the file alone is enough for ``pdo evaluate``
    id, origin               text, when known
    fitness, descriptor, learner, step, time, cell   JSON (number, list, null), when known

:func:`load_agent` also reads the older checkpoints (``.pdoc``: msgpack through ``pdo/wire/codec.py``,
tensors only) and refuses anything else with the reason. Nothing here unpickles.
"""

from __future__ import annotations

import json
import re
import struct
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pdo.records.files import atomic_write_bytes
from pdo.wire.codec import CodecError, decode_value, tensor_view, unpack

if TYPE_CHECKING:
    from pdo.config import RunConfig

FORMAT = "pdo-agent"
FORMAT_VERSION = 1
SUFFIX = ".safetensors"
LEGACY_SUFFIX = ".pdoc"  # checkpoints before format 1: msgpack, read only
KINDS = ("checkpoint", "elite")
INFO_TEXT = ("id", "origin")
INFO_JSON = ("fitness", "descriptor", "learner", "step", "time", "cell")
# safetensors dtype codes of the dtypes a PDO state may hold (those the wire allows, pdo/wire/codec.py)
DTYPES = {"F16": "float16", "F32": "float32", "F64": "float64", "I8": "int8", "I16": "int16", "I32": "int32",
          "I64": "int64", "U8": "uint8", "BOOL": "bool"}


class AgentFileError(ValueError):
    """A file that is not a readable PDO agent; the message names the file and the reason."""


@dataclass(frozen=True)
class SavedAgent:
    path: Path
    state: dict[str, np.ndarray]
    kind: str  # "checkpoint", "elite", or "legacy" (an older .pdoc checkpoint: no metadata)
    metadata: dict[str, str] = field(default_factory=dict)

    @property
    def config_yaml(self) -> str | None:
        return self.metadata.get("config")

    @property
    def info(self) -> dict[str, Any]:
        """The agent's id, fitness, descriptor, ... as far as the file says (decoded from the metadata)."""
        out: dict[str, Any] = {k: self.metadata[k] for k in INFO_TEXT if k in self.metadata}
        out |= {k: json.loads(self.metadata[k]) for k in INFO_JSON if k in self.metadata}
        return out


# ---------------------------------------------------------------------- the safetensors format


def write_tensors(path: str | Path, tensors: Mapping[str, np.ndarray], metadata: Mapping[str, str]) -> None:
    """Write a safetensors file atomically (the library's writer, which reads each array's memory as
    C-ordered: others are copied first; not by np.ascontiguousarray, which makes 0-d arrays 1-d)."""
    from safetensors.numpy import save

    arrays = {name: np.require(array, requirements="C") for name, array in tensors.items()}
    atomic_write_bytes(path, save(arrays, metadata=dict(metadata)))


def read_tensors(path: str | Path, data: bytes | None = None) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """A safetensors file's tensors (writable copies) and its ``__metadata__``; AgentFileError if malformed."""
    from safetensors import SafetensorError, deserialize

    data = Path(path).read_bytes() if data is None else data
    try:
        views = deserialize(data)  # the library checks the header and that the offsets tile the data
    except SafetensorError as exc:
        raise AgentFileError(f"{path}: not a valid safetensors file ({exc})") from None
    (size,) = struct.unpack("<Q", data[:8])
    metadata = json.loads(data[8 : 8 + size]).get("__metadata__") or {}
    tensors = {}
    for name, view in views:
        dtype = DTYPES.get(view["dtype"])
        if dtype is None:
            raise AgentFileError(f"{path}: tensor {name!r} has dtype {view['dtype']}, which no PDO agent holds")
        try:
            tensors[name] = tensor_view(dtype, view["shape"], bytes(view["data"]), name=name,
                                        check_finite=False).astype(dtype, copy=True)
        except CodecError as exc:
            raise AgentFileError(f"{path}: {exc}") from None
    return tensors, metadata


def _is_safetensors(data: bytes) -> bool:
    """8-byte little-endian header size, then a JSON object that fits in the file."""
    return len(data) >= 10 and data[8:9] == b"{" and 8 + struct.unpack("<Q", data[:8])[0] <= len(data)


# ---------------------------------------------------------------------- PDO agents


def agent_metadata(kind: str, config: RunConfig | None = None, info: Mapping[str, Any] | None = None) -> dict[str, str]:
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    metadata = {"format": FORMAT, "format_version": str(FORMAT_VERSION), "kind": kind}
    if config is not None:
        from pdo.config.loader import dump_config

        metadata |= {"run_id": config.run_id, "method": config.method, "algo": config.learner.algo,
                     "env_id": config.env.id, "config": dump_config(config)}
    for key, value in (info or {}).items():
        if key in INFO_TEXT:
            if value is not None:
                metadata[key] = str(value)
        elif key in INFO_JSON:
            metadata[key] = json.dumps(value, allow_nan=False)  # strict JSON: other tools read it too
        else:
            raise ValueError(f"unknown agent info {key!r}; known: {', '.join(INFO_TEXT + INFO_JSON)}")
    return metadata


def save_agent(path: str | Path, state: Mapping[str, np.ndarray], kind: str, config: RunConfig | None = None,
               info: Mapping[str, Any] | None = None) -> Path:
    """Write one agent (a learner state) with its metadata; ``path`` must end in ``.safetensors``."""
    path = Path(path)
    if path.suffix != SUFFIX:
        raise ValueError(f"{path}: an agent file is named *{SUFFIX}")
    write_tensors(path, state, agent_metadata(kind, config, info))
    return path


def load_agent(path: str | Path) -> SavedAgent:
    """Read an agent file (or an older ``.pdoc`` checkpoint); AgentFileError says why one is refused."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise AgentFileError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if _is_safetensors(data):
        state, metadata = read_tensors(path, data)
        if metadata.get("format") != FORMAT:
            raise AgentFileError(f"{path}: a safetensors file, but not a PDO agent (its metadata has no "
                                 f"format {FORMAT!r})")
        version = metadata.get("format_version", "")
        if not re.fullmatch(r"[0-9]{1,6}", version) or int(version) > FORMAT_VERSION:  # ASCII digits only
            raise AgentFileError(f"{path}: PDO agent format version {version!r}; this pdo reads up to "
                                 f"{FORMAT_VERSION} (a newer pdo wrote it)")
        if metadata.get("kind") not in KINDS:
            raise AgentFileError(f"{path}: unknown agent kind {metadata.get('kind')!r}")
        agent = SavedAgent(path, state, metadata["kind"], metadata)
        try:
            agent.info  # noqa: B018  (decodes the JSON values: a bad one is refused here, not later)
        except ValueError as exc:
            raise AgentFileError(f"{path}: a metadata value is not JSON ({exc})") from None
        return agent
    try:  # the older checkpoint format: msgpack of {name: tensor}, through the wire codec (no pickle)
        state = decode_value(unpack(data))
    except CodecError as exc:
        raise AgentFileError(f"{path}: not a PDO agent file: neither safetensors nor an older {LEGACY_SUFFIX} "
                             f"checkpoint ({exc})") from None
    if not isinstance(state, dict) or not state or not all(isinstance(v, np.ndarray) for v in state.values()):
        raise AgentFileError(f"{path}: msgpack, but not a learner checkpoint (a map of tensors)")
    return SavedAgent(path, state, "legacy")
