"""Text cells that a spreadsheet shows as text: the one guard of every CSV the project writes
with text from outside (participants, imported files).

A cell that a spreadsheet would run as a formula (it begins with ``=``, ``+``, ``-``, ``@``, a
space or their full-width forms, and is not a number) gets a leading ``'``, which spreadsheets
read as "text". A control character (a carriage return, a tab, an escape, a bidirectional
override, ...) is written escaped (``\\r``, ``\\t``, ``\\x1b``, ``\\u202e``): the csv module
quotes only the delimiter, the quote and the line end, so a bare carriage return would start a
new row for some readers. A line feed stays (the csv module quotes it). Like
:mod:`m2p_eval.files`, every stage may import this module.

>>> [spreadsheet_text(v) for v in ("=1+2", "-3.5", "P01", "\\uff1dSUM(A1)", "a\\rb", None)]
["'=1+2", '-3.5', 'P01', "'\\uff1dSUM(A1)", 'a\\\\rb', '']
"""

from __future__ import annotations

import unicodedata

import pandas as pd

#: First characters that make a spreadsheet read a cell as a formula (or hide one behind).
FORMULA_STARTS = frozenset("=+-@ \u3000\uff1d\uff0b\uff0d\uff20\ufe62\ufe63\ufe66\ufe6b")
_NAMED = {"\r": "\\r", "\t": "\\t", "\0": "\\0"}


def _escaped(text: str) -> str:
    """Control and format characters (Unicode Cc, Cf) as escapes; a line feed kept."""
    if text.isprintable():
        return text
    out = []
    for ch in text:
        if ch == "\n" or unicodedata.category(ch) not in ("Cc", "Cf"):
            out.append(ch)
        elif ch in _NAMED:
            out.append(_NAMED[ch])
        else:
            out.append(f"\\x{ord(ch):02x}" if ord(ch) < 0x100 else f"\\u{ord(ch):04x}")
    return "".join(out)


def _number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def spreadsheet_text(value: object) -> str:
    """``value`` as a CSV cell a spreadsheet shows as text (see the module's docstring)."""
    text = _escaped("" if value is None else str(value))
    if len(text) > 1 and text[0] in FORMULA_STARTS and not _number(text):
        return "'" + text
    return text


def spreadsheet_frame(table: pd.DataFrame) -> pd.DataFrame:
    """The table with every text cell guarded (numbers, booleans and missing values as they are)."""
    guarded = table.copy()
    for column in guarded.columns:
        if guarded[column].dtype == object or pd.api.types.is_string_dtype(guarded[column]):
            guarded[column] = guarded[column].map(
                lambda v: spreadsheet_text(v) if isinstance(v, str) else v
            )
    return guarded
