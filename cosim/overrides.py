"""Parameter overrides as people type them: `block.param=VALUE` items whose values are TOML
literals (the command line's --set, sweep cells, the gallery's --set).  A value that is NaN
or overflows (1e400, 1e308*10, an integer beyond TOML's 64 bits) is refused naming the
parameter; `inf` spelled out is taken, as in a diagram file (a limit set to none)."""
import math
import numbers
import tomllib

from .errors import CosimError
from .loader import MAX_FILE_BYTES, MAX_NESTING

MAX_INTEGER = 2**63 - 1        # TOML's integers are 64-bit


def parse_sets(items):
    """--set block.param=value items -> {"block.param": value}; values are TOML literals."""
    out = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or "." not in key:
            raise CosimError(f"--set {item[:60]!r}: write BLOCK.PARAM=VALUE")
        key = key.strip()
        out[key] = toml_value(f"--set {key}", text)
        finite(out[key], text, f"--set {key}={text.strip()[:60]}")
    return out


def finite(value, text, where):
    """CosimError naming `where` if a number in value (nested lists and tables, arithmetic
    strings) is NaN, or is infinite while its text does not say inf: it overflowed."""
    from .expr import evaluate
    stack = [value]
    while stack:
        item = stack.pop()
        if isinstance(item, dict):
            stack.extend(item.values())
        elif isinstance(item, list):
            stack.extend(item)
        elif isinstance(item, str):
            try:
                stack.append(evaluate(item))
            except ValueError:
                pass            # not arithmetic (a name, a file, an equation): the block's to check
        elif isinstance(item, numbers.Integral) and not isinstance(item, bool) \
                and abs(item) > MAX_INTEGER:
            raise CosimError(f"{where}: the integer does not fit in 64 bits")
        elif isinstance(item, float) and math.isnan(item):
            raise CosimError(f"{where}: not a number (NaN)")
        elif isinstance(item, float) and math.isinf(item) and "inf" not in text.lower():
            raise CosimError(f"{where}: the value overflows a double (at most about 1.8e308)")


def toml_value(option, text):
    """A TOML literal (a bare word that is none: the string itself); CosimError naming option."""
    if len(text) > MAX_FILE_BYTES:
        raise CosimError(f"{option}: a value of {len(text)} characters")
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text
    except RecursionError:
        raise CosimError(f"{option}: the value nests more than {MAX_NESTING} levels") from None
