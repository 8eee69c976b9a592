"""User strings shown to people — on a terminal, in a page — with nothing hidden in them.

A recording's file name, a category a user added, a manifest's ``name=``: any of them can
hold control characters (a terminal's escape sequences set its title or clear the screen)
or, from a file system's raw bytes, lone surrogates that no encoding can write.
:func:`visible` keeps every other character and spells those out as Python does
(``\\x1b``, ``\\udcff``), so what is shown is what is there.
"""

import re

# C0 controls but tab and newline, DEL, C1 controls, lone surrogates, and the bidirectional
# overrides and isolates (text that reads differently from what it holds)
_HIDDEN = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f\ud800-\udfff\u202a-\u202e\u2066-\u2069]")


def _spelled(match: re.Match) -> str:
    code = ord(match.group())
    return f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}"


def visible(text, *, newlines: bool = True) -> str:
    """``text`` (any value, as ``str``) with control characters, lone surrogates and
    bidirectional overrides spelled out (``\\x1b``); tab and newline kept unless
    ``newlines=False`` (one line: they are spelled out too)."""
    out = _HIDDEN.sub(_spelled, str(text))
    if not newlines:
        out = out.replace("\t", "\\t").replace("\n", "\\n")
    return out
