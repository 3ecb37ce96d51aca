"""Plain arithmetic in diagram files, parsed with `ast` and never `eval`.

Allowed: numbers, `pi`, `e`, `inf`, + - * / ** and unary minus, parentheses,
lists, and the functions sqrt, sin, cos, tan, radians, degrees.
"""
import ast
import math
import operator

_OPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
        ast.Div: operator.truediv, ast.Pow: operator.pow}
_NAMES = {"pi": math.pi, "e": math.e, "inf": math.inf}
_FUNCS = {"sqrt": math.sqrt, "sin": math.sin, "cos": math.cos, "tan": math.tan,
          "radians": math.radians, "degrees": math.degrees}


def evaluate(text):
    """Value of an arithmetic expression string; ValueError if it is anything else."""
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ValueError(f"'{text}' is not an arithmetic expression") from exc
    try:
        return _eval(tree.body, text)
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
        return _OPS[type(node.op)](_eval(node.left, text), _eval(node.right, text))
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        value = _eval(node.operand, text)
        return -value if isinstance(node.op, ast.USub) else value
    if isinstance(node, ast.List):
        return [_eval(item, text) for item in node.elts]
    if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
            and node.func.id in _FUNCS and len(node.args) == 1 and not node.keywords):
        return _FUNCS[node.func.id](_eval(node.args[0], text))
    raise ValueError(f"'{text}' is not plain arithmetic (only numbers, pi, + - * / **, "
                     f"sqrt/sin/cos/tan/radians/degrees are allowed)")
