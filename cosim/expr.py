"""Plain arithmetic in diagram files, parsed with `ast` and never `eval`.

Allowed: numbers, `pi`, `e`, `inf`, + - * / ** and unary minus, parentheses,
lists, and the functions sqrt, sin, cos, tan, radians, degrees. Arithmetic takes
numbers, not lists. An expression has at most MAX_LENGTH characters and nests at
most MAX_DEPTH levels.
"""
import ast
import math
import operator

_OPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
        ast.Div: operator.truediv, ast.Pow: operator.pow}
_NAMES = {"pi": math.pi, "e": math.e, "inf": math.inf}
MAX_LENGTH = 10_000
MAX_DEPTH = 100
_FUNCS = {"sqrt": math.sqrt, "sin": math.sin, "cos": math.cos, "tan": math.tan,
          "radians": math.radians, "degrees": math.degrees}


def evaluate(text):
    """Value of an arithmetic expression string; ValueError if it is anything else."""
    if len(text) > MAX_LENGTH:
        raise ValueError(f"an expression of {len(text)} characters (at most {MAX_LENGTH})")
    shown = text if len(text) <= 60 else text[:60] + "..."
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except (SyntaxError, RecursionError, MemoryError) as exc:
        raise ValueError(f"'{shown}' is not an arithmetic expression") from exc
    _check_depth(tree.body, shown)
    try:
        return _eval(tree.body, shown)
    except ArithmeticError as exc:       # 1/0, 10.0**400
        reason = "division by zero" if isinstance(exc, ZeroDivisionError) else "result too large"
        raise ValueError(f"'{text}': {reason}") from None


def _eval(node, text):
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) \
            and not isinstance(node.value, bool):
        return float(node.value)       # floats: 9**9**9 overflows at once instead of running on
    if isinstance(node, ast.Name) and node.id in _NAMES:
        return _NAMES[node.id]
    if isinstance(node, ast.BinOp) and type(node.op) in _OPS:
        return _OPS[type(node.op)](_number(node.left, text), _number(node.right, text))
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        value = _number(node.operand, text)
        return -value if isinstance(node.op, ast.USub) else value
    if isinstance(node, ast.List):
        return [_eval(item, text) for item in node.elts]
    if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
            and node.func.id in _FUNCS and len(node.args) == 1 and not node.keywords):
        return _FUNCS[node.func.id](_number(node.args[0], text))
    raise ValueError(f"'{text}' is not plain arithmetic (only numbers, pi, + - * / **, "
                     f"sqrt/sin/cos/tan/radians/degrees are allowed)")


def _number(node, text):
    value = _eval(node, text)
    if isinstance(value, list):
        raise ValueError(f"'{text}': arithmetic takes numbers, not lists (write each element)")
    return value


def _check_depth(root, text):
    """ValueError if the tree nests deeper than MAX_DEPTH (checked without recursion)."""
    stack = [(root, 1)]
    while stack:
        node, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise ValueError(f"'{text}' nests more than {MAX_DEPTH} levels")
        stack.extend((child, depth + 1) for child in ast.iter_child_nodes(node))
