"""Reading and writing result JSON files (docs/design.md section 7)."""
from __future__ import annotations

import json
from pathlib import Path

from ..errors import FileFormatError
from ..schema import Result
from .atomic import write_text


def write_result(result: Result, path: str | Path) -> Path:
    """Atomically write ``result`` as canonical JSON (with its ``stats.environment``, see
    :meth:`Result.to_dict`)."""
    return write_text(path, result.to_json())


def read_result(path: str | Path) -> Result:
    """Read a result JSON; FileFormatError / SchemaError name the file and the fix."""
    path = Path(path)
    if not path.is_file():
        raise FileFormatError(where=path, expected="a result JSON file", found="no such file",
                              fix="check the path")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FileFormatError(where=path, expected="a JSON result file",
                              found=f"invalid JSON ({exc.__class__.__name__})",
                              fix="pass a file written by 'vlrc-eval ... -o FILE'") from None
    return Result.from_dict(data, where=str(path))
