# SPDX-License-Identifier: MIT
"""hal_circuitpy's tick arithmetic stays within a 32-bit port's small ints (+-2**30), operands included.

The unix VM has 63-bit small ints, so a constant like 2**30 (a heap-allocated big int on a 32-bit
CircuitPython board, and every operation with it allocates) would pass unnoticed there. Here the module is
recompiled on CPython with every binary/unary operation, augmented assignment and comparison routed
through a check of its integer operands and result, then Clock is driven across supervisor.ticks_ms()'s
2**29 wrap and MicroPython's 2**30 tick period, with sleeps and a polled timer.
"""

import ast
import operator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "board" / "softhand_fw" / "hal_circuitpy.py"
LIMIT = 1 << 30

_OPS = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.FloorDiv: operator.floordiv,
    ast.Mod: operator.mod,
    ast.LShift: operator.lshift,
    ast.RShift: operator.rshift,
    ast.BitAnd: operator.and_,
    ast.BitOr: operator.or_,
    ast.BitXor: operator.xor,
    ast.Div: operator.truediv,
    ast.Pow: operator.pow,
}
_BY_NAME = {k.__name__: f for k, f in _OPS.items()}


class Checker:
    def __init__(self):
        self.bad = []
        self.n = 0

    def val(self, v, line):
        if isinstance(v, int) and not isinstance(v, bool):
            self.n += 1
            if not -LIMIT <= v < LIMIT:
                self.bad.append((line, v))
        return v

    def bin(self, op, a, b, line):
        """``op``: the ast operator class name ("Add", "LShift", ...)."""
        self.val(a, line)
        self.val(b, line)
        return self.val(_BY_NAME[op](a, b), line)

    def neg(self, a, line):
        return self.val(-self.val(a, line), line)


class _Instrument(ast.NodeTransformer):
    def _call(self, name, args, node):
        return ast.copy_location(
            ast.Call(
                func=ast.Attribute(value=ast.Name("_CHK", ast.Load()), attr=name, ctx=ast.Load()),
                args=args,
                keywords=[],
            ),
            node,
        )

    def visit_BinOp(self, node):
        self.generic_visit(node)
        return self._call(
            "bin", [ast.Constant(type(node.op).__name__), node.left, node.right, ast.Constant(node.lineno)], node
        )

    def visit_UnaryOp(self, node):
        self.generic_visit(node)
        if isinstance(node.op, ast.USub):
            return self._call("neg", [node.operand, ast.Constant(node.lineno)], node)
        return node

    def visit_Compare(self, node):
        self.generic_visit(node)
        node.left = self._call("val", [node.left, ast.Constant(node.lineno)], node)
        node.comparators = [self._call("val", [c, ast.Constant(node.lineno)], node) for c in node.comparators]
        return node

    def visit_AugAssign(self, node):
        self.generic_visit(node)
        load = ast.parse(ast.unparse(node.target), mode="eval").body
        value = self._call(
            "bin", [ast.Constant(type(node.op).__name__), load, node.value, ast.Constant(node.lineno)], node
        )
        return ast.copy_location(ast.Assign(targets=[node.target], value=value), node)


def _load():
    tree = _Instrument().visit(ast.parse(SRC.read_text()))
    ast.fix_missing_locations(tree)
    chk = Checker()
    ns = {"__name__": "hal_circuitpy_checked", "_CHK": chk}
    exec(compile(tree, str(SRC), "exec"), ns)
    return ns, chk


class _Sup:
    def __init__(self, ms):
        self.ms = ms

    def ticks_ms(self):
        return self.ms % (1 << 29)


class _Micro:
    def __init__(self, sup):
        self.sup = sup
        self.us = 0

    def delay_us(self, n):
        self.us += n


class _Time:
    def __init__(self, sup):
        self.sup = sup

    def sleep(self, s):
        self.sup.ms += int(round(s * 1000))


def test_tick_arithmetic_never_leaves_small_ints():
    ns, chk = _load()
    assert chk.bad == [], chk.bad  # module level (constants) included
    Clock, Timer = ns["Clock"], ns["Timer"]
    for start in (0, (1 << 29) - 40, (1 << 29) + 17, (1 << 30) - 25, 3 * (1 << 29) - 3):
        sup = _Sup(start)
        c = Clock(_Time(sup), sup, _Micro(sup))
        fired = []
        Timer(c, 200, lambda t: fired.append(c.ticks_ms()))
        prev = c.ticks_us()
        for i in range(3000):
            c.sleep_us(20)  # mux settle
            c.sleep_us(4000 + (i % 7) * 300)
            c.sleep_ms(i % 3)
            now = c.ticks_us()
            d = c.ticks_diff(now, prev)
            assert 0 <= d <= 8000, (start, i, d)
            nxt = c.ticks_add(now, 5000)
            assert c.ticks_diff(nxt, now) == 5000
            assert c.ticks_diff(c.ticks_add(now, -5000), now) == -5000
            assert c.ticks_diff(now, c.ticks_add(now, (1 << 29) - 1)) == -((1 << 29) - 1)
            prev = now
        assert len(fired) >= 60
        sup.ms += (1 << 29) - 1000  # a long way on: ticks still consistent, still small
        c.ticks_ms()
    assert chk.n > 100000
    assert chk.bad == [], chk.bad[:10]


def test_checker_catches_a_big_constant():
    """The instrumentation works: an expression with 2**30 as an operand is reported."""
    chk = Checker()
    tree = _Instrument().visit(ast.parse("M = 1 << 29\ndef f(b):\n    return (M + M) - b\n"))
    ast.fix_missing_locations(tree)
    ns = {"_CHK": chk}
    exec(compile(tree, "<t>", "exec"), ns)
    assert ns["f"](5) == (1 << 30) - 5
    assert chk.bad and chk.bad[0][1] == 1 << 30
