"""Parameter spaces of a sweep: grids, tables of cases (CSV or TOML) and random samples.

A run is a dict {parameter path: value}. A path names a block parameter as
``--set`` does (``controller.P``, ``sub/inner.k``), an element of a vector
parameter (``controller.P[2]``, 1-based) or a key inside a table parameter
(``robot.scales.m2``). Spaces combine as a product: every grid point with
every case with every sample.
"""
import csv
import fnmatch
import hashlib
import io
import itertools
import json
import math
import os
import re
import tomllib

import numpy as np

from cosim.errors import CosimError, DiagramError
from cosim.infiles import read_text

from .check import MAX_CASES_BYTES, finite, runs as check_runs, whole

_DISTRIBUTION = re.compile(r"^\s*(uniform|normal|choice)\s*\((.*)\)\s*$")


def grid(axes):
    """All combinations of {path: [values]} (the first path varies slowest)."""
    for path, values in axes.items():
        if not isinstance(values, list) or not values:
            raise CosimError(f"--grid {path}: give a non-empty list of values, e.g. '{path}=[0.5, 1, 2]'")
    check_runs(math.prod(len(v) for v in axes.values()), "the --grid axes")
    names = list(axes)
    return [dict(zip(names, combo)) for combo in itertools.product(*(axes[n] for n in names))]


def sample(distributions, n, seed=0):
    """n random runs; distributions map a path to 'uniform(lo, hi)', 'normal(mean, std)' or 'choice(a, b, ...)'."""
    if n is None or isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise CosimError("--sample needs a number of runs -n N (N >= 1)")
    check_runs(n, "-n")
    rng = np.random.default_rng(whole(seed, "--seed"))
    columns = {}
    for path, text in distributions.items():
        match = _DISTRIBUTION.match(str(text))
        if not match:
            raise CosimError(f"--sample {path}={text}: write uniform(lo, hi), normal(mean, std) or choice(a, b, ...)")
        kind, body = match.groups()
        args = _literal(f"[{body}]", f"--sample {path}")
        if kind == "choice":
            if not args:
                raise CosimError(f"--sample {path}: choice() needs at least one value")
            columns[path] = [args[i] for i in rng.integers(0, len(args), n)]
            continue
        if len(args) != 2 or not all(isinstance(a, (int, float)) and not isinstance(a, bool) for a in args):
            raise CosimError(f"--sample {path}: {kind}() takes two numbers, got {body!r}")
        lo, hi = (float(a) for a in args)
        finite((lo, hi, hi - lo), f"--sample {path}={text}")
        if kind == "uniform" and not lo <= hi or kind == "normal" and hi < 0:
            raise CosimError(f"--sample {path}: {kind}({body}) is empty (lo <= hi, std >= 0)")
        values = rng.uniform(lo, hi, n) if kind == "uniform" else rng.normal(lo, hi, n)
        columns[path] = [float(v) for v in values]
    return [{p: columns[p][i] for p in columns} for i in range(n)]


def cases(path, diagram=None):
    """Runs from a table of cases: CSV (a header of paths, one run a row, cells TOML literals)
    or TOML (``cases = [{...}, ...]`` or ``[[cases]]``; or factors, see read_factors).
    ``diagram`` (a file name) selects the factors that apply to it."""
    if str(path).endswith(".csv"):
        text = read_text(path, MAX_CASES_BYTES, "cases file").removeprefix("\ufeff")  # a BOM
        reader = csv.DictReader(io.StringIO(text, newline=""))
        runs = []
        try:
            _check_header(reader.fieldnames, path)
            for row in reader:
                check_runs(len(runs) + 1, "the rows of the cases file")
                if None in row:
                    raise CosimError(f"{path}:{reader.line_num}: {len(reader.fieldnames) + len(row[None])} "
                                     f"cells, the header has {len(reader.fieldnames)}")
                runs.append({k.strip(): _literal(v, f"{path}:{reader.line_num}: {k.strip()}")
                             for k, v in row.items() if v not in (None, "")})
        except csv.Error as exc:
            raise CosimError(f"{path}:{reader.line_num}: not a CSV table ({exc})") from None
        if not runs:
            raise CosimError(f"{path}: no cases (a header of paths, then one row per run)")
        return runs
    factors = read_factors(path, diagram)
    check_runs(math.prod(len(f) for f in factors.values()), f"the factors of {path}")
    return [dict(itertools.chain.from_iterable(c.items() for c in combo))
            for combo in itertools.product(*factors.values())]


def _check_header(names, path):
    """CosimError unless the CSV header names each column once, none empty."""
    if not names:
        raise CosimError(f"{path}: no cases (a header of paths, then one row per run)")
    seen = set()
    for k, name in enumerate(names):
        if not name.strip():
            raise CosimError(f"{path}:1: column {k + 1} has no name (a parameter path)")
        if name.strip() in seen:
            raise CosimError(f"{path}:1: column '{name.strip()}' appears twice")
        seen.add(name.strip())


def read_factors(path, diagram=None):
    """{factor name: [case, ...]} of a TOML sweep specification.

    ``cases = [...]`` is one factor; ``[factors.NAME]`` tables with ``cases``
    (and optionally ``diagrams``, file-name patterns such as "joint_step*")
    are several, whose product is the set of runs.
    """
    text = read_text(path, MAX_CASES_BYTES, "cases file")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CosimError(f"{path}: not a valid TOML file ({exc})") from None
    except RecursionError:
        raise CosimError(f"{path}: values nest too deeply") from None
    unknown = sorted(set(data) - {"cases", "factors", "description"})
    if unknown:
        raise CosimError(f"{path}: unknown key '{unknown[0]}' (cases, factors, description)")
    factors = {}
    if "cases" in data:
        factors["cases"] = data["cases"]
    if not isinstance(data.get("factors", {}), dict):
        raise CosimError(f"{path}: 'factors' must be tables [factors.NAME] with a list 'cases'")
    for name, factor in data.get("factors", {}).items():
        if not isinstance(factor, dict) or not isinstance(factor.get("cases"), list):
            raise CosimError(f"{path}: [factors.{name}] needs a list 'cases'")
        patterns = factor.get("diagrams", ["*"])
        if diagram is not None and not any(fnmatch.fnmatch(os.path.basename(str(diagram)), p) for p in patterns):
            continue
        factors[name] = factor["cases"]
    for name, items in factors.items():
        if not isinstance(items, list) or not all(isinstance(c, dict) for c in items) or not items:
            raise CosimError(f"{path}: {name}: cases must be a non-empty list of tables {{path = value}}")
    if not factors:
        raise CosimError(f"{path}: no cases for {diagram or 'the diagram'}")
    return factors


def product(*spaces):
    """The runs of several spaces combined (empty spaces are left out)."""
    spaces = [s for s in spaces if s]
    if not spaces:
        return [{}]
    check_runs(math.prod(len(s) for s in spaces), "the spaces together")
    seen = set()
    for paths in (set().union(*s) for s in spaces):     # one space's value would hide the other's
        both = sorted(paths & seen)
        if both:
            raise CosimError(f"'{both[0]}' is in two of --grid, --cases and --sample: give each "
                             f"parameter in one of them")
        seen |= paths
    return [dict(itertools.chain.from_iterable(r.items() for r in combo)) for combo in itertools.product(*spaces)]


def run_id(params):
    """A stable id of a run's parameters (12 hex digits)."""
    return hashlib.sha1(json.dumps(params, sort_keys=True, default=float).encode()).hexdigest()[:12]


def overrides(diagram, params):
    """Loader overrides {'block.param': value} for a run, merging element and table-key paths into
    the diagram's own values (``diagram``: the loaded base diagram)."""
    out = {}
    for path, value in params.items():
        block, param, keys, index = _split(path)
        key = f"{block}.{param}"
        if not keys and index is None:
            out[key] = value
            continue
        if key not in out:
            out[key] = _copy(_base_value(diagram, block, param, path))
        if index is not None:
            vector = out[key]
            if not isinstance(vector, list) or not 1 <= index <= len(vector):
                raise CosimError(f"{path}: '{key}' has no element {index}")
            vector[index - 1] = value
        else:
            table = out[key]
            for k in keys[:-1]:
                table = table.setdefault(k, {}) if isinstance(table, dict) else None
            if not isinstance(table, dict):
                raise CosimError(f"{path}: '{key}' is not a table parameter")
            table[keys[-1]] = value
    return out


def check_paths(diagram, paths):
    """DiagramError naming the first path that has no block or parameter in the loaded ``diagram``."""
    for path in paths:
        value_of(diagram, path)


def value_of(diagram, path):
    """The value of a parameter path in a loaded diagram (lists for vectors)."""
    block, param, keys, index = _split(path)
    value = _base_value(diagram, block, param, path)
    for key in keys:
        if not isinstance(value, dict) or key not in value:
            return None                     # a key a table parameter may have but does not set
        value = value[key]
    if index is not None:
        if not isinstance(value, list) or not 1 <= index <= len(value):
            raise DiagramError(f"{path}: '{block}.{param}' has no element {index}")
        value = value[index - 1]
    return value


def _split(path):
    head, _, rest = path.partition(".")
    if not head or not rest:
        raise CosimError(f"parameter {path!r}: write BLOCK.PARAM (or BLOCK.PARAM.KEY, BLOCK.PARAM[i])")
    parts = rest.split(".")
    index = None
    match = re.match(r"^(\w+)\[(\d+)\]$", parts[0])
    if match:
        parts[0], index = match.group(1), int(match.group(2))
        if len(parts) > 1:
            raise CosimError(f"parameter {path!r}: an element index ends the path")
    return head, parts[0], parts[1:], index


def _base_value(diagram, block, param, path):
    target = diagram
    names = block.split("/")
    for i, name in enumerate(names):
        blocks = getattr(target, "blocks", {})
        if name not in blocks:
            raise DiagramError(f"{path}: no such block '{'/'.join(names[:i + 1])}' in the diagram "
                               f"(blocks: {', '.join(blocks)})")
        target = blocks[name]
        if i < len(names) - 1:
            target = target.diagram
    values = target.param_values
    if param not in values:
        raise DiagramError(f"{path}: block '{block}' has no parameter '{param}' "
                         f"(known: {', '.join(sorted(values))})")
    value = values[param]
    return value.tolist() if hasattr(value, "tolist") else value


def _copy(value):
    return json.loads(json.dumps(value, default=float))


def _literal(text, where):
    """A cell's TOML value (a bare word that is none: the text); a cell that opens a list, a
    table or a quoted string but is not one is refused."""
    from cosim.overrides import toml_value
    if not text.strip():
        return text
    value = toml_value(where, text)
    if isinstance(value, str) and value == text and text.strip()[0] in "[{\"'":
        raise CosimError(f"{where}: {text[:40]!r} is not a TOML value")
    return value
