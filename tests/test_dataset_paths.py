"""Nothing outside vlrc_eval/datasets/ builds a KITTI path (docs/design.md section 8,
"Datasets"): no string token of the package's code names ``image_2``, ``velodyne``,
``calib.txt``, ``times.txt`` or ``poses/``. Comments and docstrings may describe the layout;
code and help strings take the names from datasets/kitti_names.py (re-exported by
datasets/kitti.py).
"""
import io
import tokenize
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "vlrc_eval"
WORDS = ("image_2", "velodyne", "calib.txt", "times.txt", "poses/")
# a docstring is a string statement: after these tokens, and followed by the end of its line
BEFORE_DOCSTRING = {tokenize.INDENT, tokenize.DEDENT, tokenize.NEWLINE, tokenize.NL,
                    tokenize.COMMENT, tokenize.ENCODING}
FSTRING_PARTS = {getattr(tokenize, n) for n in ("FSTRING_START", "FSTRING_MIDDLE",
                                                 "FSTRING_END") if hasattr(tokenize, n)}


def _string_runs(tokens):
    """(text, index of the first token, index after the last) of every string literal:
    STRING tokens, and on Python 3.12+ the parts of an f-string joined."""
    i = 0
    while i < len(tokens):
        tok = tokens[i]
        if tok.type == tokenize.STRING:
            yield tok.string, i, i + 1
            i += 1
        elif FSTRING_PARTS and tok.type == tokenize.FSTRING_START:
            j, depth, text = i, 0, ""
            while j < len(tokens):
                t = tokens[j]
                depth += t.type == tokenize.FSTRING_START
                depth -= t.type == tokenize.FSTRING_END
                text += t.string
                j += 1
                if depth == 0:
                    break
            yield text, i, j
            i = j
        else:
            i += 1


def layout_strings(source: str) -> list[tuple[int, str]]:
    """(line, literal) of every string literal of ``source`` that names a KITTI file or folder
    and is not a docstring. Adjacent literals of one expression count one by one."""
    tokens = list(tokenize.generate_tokens(io.StringIO(source).readline))
    found = []
    for text, start, stop in _string_runs(tokens):
        if not any(w in text for w in WORDS):
            continue
        before = tokens[start - 1].type if start else tokenize.ENCODING
        after = tokens[stop].type if stop < len(tokens) else tokenize.ENDMARKER
        docstring = before in BEFORE_DOCSTRING and after in (tokenize.NEWLINE,
                                                             tokenize.ENDMARKER)
        if not docstring:
            found.append((tokens[start].start[0], text))
    return found


def test_no_module_outside_datasets_builds_a_kitti_path():
    bad = []
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(PKG)
        if rel.parts[0] == "datasets" or "__pycache__" in rel.parts:
            continue
        for line, text in layout_strings(path.read_text(encoding="utf-8")):
            bad.append(f"vlrc_eval/{rel.as_posix()}:{line}: {text[:70]}")
    assert not bad, ("KITTI file names outside vlrc_eval/datasets/ (take them from "
                     "datasets/kitti.py):\n" + "\n".join(bad))


def test_the_check_catches_a_planted_path_and_spares_a_docstring():
    planted = (
        '"""Module docstring: ROOT/sequences/SS/image_2 may be described here."""\n'
        "from pathlib import Path\n"
        "\n"
        "\n"
        "def images(root):\n"
        '    """Reads ROOT/sequences/SS/calib.txt and the velodyne scans."""\n'
        "    # a comment about times.txt is fine\n"
        '    return Path(root) / "sequences/00/image_2"\n'
        "\n"
        "\n"
        "def poses(root, seq):\n"
        '    return f"{root}/poses/{seq}.txt"\n'
        "\n"
        "\n"
        "HELP = (\"KITTI root \"\n"
        '        "(velodyne scans).")\n'
    )
    found = layout_strings(planted)
    assert [line for line, _ in found] == [8, 12, 16]
    assert found[0][1] == '"sequences/00/image_2"'
    assert "poses/" in found[1][1] and "velodyne" in found[2][1]


def test_a_string_argument_on_its_own_line_is_code_not_a_docstring():
    source = ("x = open(\n"
              '    "calib.txt"\n'
              ")\n")
    assert layout_strings(source) == [(2, '"calib.txt"')]
