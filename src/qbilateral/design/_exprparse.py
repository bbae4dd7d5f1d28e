"""A safe parser of rational functions of ``s`` typed by users (Q files, CLI text).

User text is never handed to ``sympy.sympify`` (which runs ``eval``: a Q entry
``__import__('os').system(...)`` would run the command).  This module reads a small
grammar of its own and builds the element of ``Q(s)`` directly; nothing is evaluated but
the arithmetic below, on exact rationals::

    expr   := term  (("+" | "-") term)*
    term   := unary (("*" | "/") unary)*
    unary  := ("+" | "-") unary | power
    power  := atom [("**" | "^") exponent]          (no chains: 2**3**4 is refused)
    exponent := ["-"] INTEGER | "(" ["-"] INTEGER ")"
    atom   := NUMBER | "s" | "(" expr ")"
    NUMBER := decimal digits with an optional fraction and exponent: 700, 5.1e-5, .5, 3E8

A number is the exact rational of its decimal text (``5.1e-5`` is 51/1000000), as for
numbers given on the command line (:func:`qbilateral.design._rational.exact`).

The work is bounded *before* it is done, so that no input can take minutes or gigabytes:

=====================================  ================================================
the text                               at most :data:`MAX_TEXT` characters
a number's digits / decimal exponent   at most :data:`MAX_DIGITS` / :data:`MAX_DECIMAL_EXPONENT`
a power's exponent                     an integer literal, ``|n| <= MAX_DEGREE``
every intermediate result              numerator and denominator degree <= :data:`MAX_DEGREE`,
                                       coefficients of at most :data:`MAX_COEFF_BITS` bits
parentheses nesting                    at most :data:`MAX_NESTING` levels
=====================================  ================================================

Every refusal is a :class:`~qbilateral._errors.ParameterError` naming the entry, the text
(shortened) and the rule.

Examples
--------
>>> from qbilateral.design import _rational as R
>>> R.to_expr(parse_rational("-(2*700**2*s + 700**3)/(s**3 + 1400*s**2 + 980000*s + 343e6)"))
-980000*(s + 350)/((s + 700)*(s**2 + 700*s + 490000))
>>> parse_rational("__import__('os').system('id')")
Traceback (most recent call last):
...
qbilateral._errors.ParameterError: Q must be a rational function of s: numbers, s, + - * / ** ( ) (unexpected character '_' at position 1), got "__import__('os').system('id')"
"""

from __future__ import annotations

import re
from fractions import Fraction

from .._errors import ParameterError

__all__ = [
    "parse_rational",
    "check_element",
    "MAX_TEXT",
    "MAX_DEGREE",
    "MAX_DIGITS",
    "MAX_DECIMAL_EXPONENT",
    "MAX_COEFF_BITS",
    "MAX_NESTING",
]

#: Longest accepted text [characters].
MAX_TEXT = 10_000
#: Highest degree of any numerator or denominator, and largest |exponent| of a power.
MAX_DEGREE = 24
#: Most significant digits in one number.
MAX_DIGITS = 40
#: Largest |decimal exponent| of one number (1e300 is accepted, 1e301 is not).
MAX_DECIMAL_EXPONENT = 300
#: Largest bit length of any coefficient's numerator or denominator (about 1230 decimal digits).
MAX_COEFF_BITS = 4096
#: Deepest nesting of parentheses.
MAX_NESTING = 64

_TOKEN = re.compile(
    r"\s*(?:(?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)|(?P<s>s)|(?P<op>\*\*|[-+*/^()]))"
)


def _shown(text: str) -> str:
    return text if len(text) <= 80 else text[:60] + " ... " + text[-15:]


class _Parser:
    def __init__(self, text: str, name: str):
        from . import _rational as R

        self.R = R
        self.text = text
        self.name = name
        self.tokens = self._tokenize()
        self.i = 0
        self.depth = 0

    def fail(self, why: str):
        raise ParameterError(self.name, _shown(self.text), f"a rational function of s: numbers, s, + - * / ** ( ) ({why})")

    def _tokenize(self):
        out, pos, text = [], 0, self.text
        while pos < len(text):
            m = _TOKEN.match(text, pos)
            if m is None or m.end() == pos:
                rest = text[pos:].lstrip()
                if not rest:
                    break
                where = len(text) - len(rest) + 1
                self.fail(f"unexpected character {rest[0]!r} at position {where}")
            kind = m.lastgroup
            out.append((kind, m.group(kind), m.start(kind) + 1))
            pos = m.end()
        out.append(("end", "", len(text) + 1))
        return out

    # -- tokens -------------------------------------------------------------------------
    def peek(self):
        return self.tokens[self.i]

    def take(self):
        tok = self.tokens[self.i]
        self.i += 1
        return tok

    def expect_op(self, op: str):
        kind, val, pos = self.take()
        if kind != "op" or val != op:
            self.fail(f"expected {op!r} at position {pos}, found {val or 'the end'!r}")

    # -- grammar ------------------------------------------------------------------------
    def parse(self):
        if not self.text.strip():
            self.fail("the text is empty")
        value = self.expr()
        kind, val, pos = self.peek()
        if kind != "end":
            self.fail(f"unexpected {val!r} at position {pos}")
        return value

    def expr(self):
        value = self.term()
        while self.peek()[0] == "op" and self.peek()[1] in ("+", "-"):
            op = self.take()[1]
            rhs = self.term()
            value = self.check(value + rhs if op == "+" else value - rhs)
        return value

    def term(self):
        value = self.unary()
        while self.peek()[0] == "op" and self.peek()[1] in ("*", "/"):
            op, pos = self.take()[1], self.peek()[2]
            rhs = self.unary()
            if op == "/":
                if rhs == self.R.FIELD(0):
                    self.fail(f"division by zero at position {pos}")
                value = value / rhs
            else:
                value = value * rhs
            value = self.check(value)
        return value

    def unary(self):
        if self.peek()[0] == "op" and self.peek()[1] in ("+", "-"):
            op = self.take()[1]
            self.nest(+1)
            value = self.unary()
            self.nest(-1)
            return -value if op == "-" else value
        return self.power()

    def power(self):
        base = self.atom()
        if self.peek()[0] == "op" and self.peek()[1] in ("**", "^"):
            self.take()
            n, pos = self.exponent()
            if n < 0 and base == self.R.FIELD(0):
                self.fail(f"0 to a negative power at position {pos}")
            # bound the result before computing it: degree and coefficient size grow n-fold
            deg = max(base.numer.degree(), base.denom.degree(), 0)
            bits = max(_max_bits(base.numer), _max_bits(base.denom), 1)
            if deg * abs(n) > MAX_DEGREE:
                self.fail(f"the power at position {pos} has degree {deg * abs(n)} > {MAX_DEGREE}")
            if bits * abs(n) > MAX_COEFF_BITS:
                self.fail(f"the power at position {pos} has coefficients of over {MAX_COEFF_BITS} bits")
            # x**0 = 1 (0**0 included, as sympy); a negative power as 1 / x**n
            value = self.R.FIELD(1) if n == 0 else base**n if n > 0 else self.R.FIELD(1) / base ** (-n)
            if self.peek()[0] == "op" and self.peek()[1] in ("**", "^"):
                self.fail(f"chained powers at position {self.peek()[2]} (write a**(b*c) as one integer exponent)")
            return self.check(value)
        return base

    def exponent(self):
        paren = self.peek()[0] == "op" and self.peek()[1] == "("
        if paren:
            self.take()
        sign = 1
        if self.peek()[0] == "op" and self.peek()[1] in ("+", "-"):
            sign = -1 if self.take()[1] == "-" else 1
        kind, val, pos = self.take()
        if kind != "num" or not val.isdigit():
            self.fail(f"the exponent at position {pos} must be an integer literal, found {val or 'the end'!r}")
        if len(val) > 3 or int(val) > MAX_DEGREE:
            self.fail(f"the exponent {val} at position {pos} is larger than {MAX_DEGREE}")
        if paren:
            self.expect_op(")")
        return sign * int(val), pos

    def atom(self):
        kind, val, pos = self.take()
        if kind == "num":
            return self.R.FIELD(self.R.exact(_number(val, self.fail, pos)))
        if kind == "s":
            return self.R.S
        if kind == "op" and val == "(":
            self.nest(+1)
            value = self.expr()
            self.expect_op(")")
            self.nest(-1)
            return value
        self.fail(f"expected a number, s or '(' at position {pos}, found {val or 'the end'!r}")

    def nest(self, d: int):
        self.depth += d
        if self.depth > MAX_NESTING:
            self.fail(f"nesting deeper than {MAX_NESTING} levels")

    def check(self, el):
        try:
            check_element(el, self.name)
        except ParameterError as exc:
            self.fail(exc.valid)
        return el


def _max_bits(poly) -> int:
    return max((max(int(c.numerator).bit_length(), int(c.denominator).bit_length()) for c in poly.coeffs()), default=0)


def _number(text: str, fail, pos: int) -> Fraction:
    mant, _, exp = text.lower().partition("e")
    digits = mant.replace(".", "").lstrip("0")
    if len(digits) > MAX_DIGITS:
        fail(f"the number at position {pos} has more than {MAX_DIGITS} digits")
    if exp and (len(exp.lstrip("+-")) > 4 or abs(int(exp)) > MAX_DECIMAL_EXPONENT):
        fail(f"the number at position {pos} has a decimal exponent beyond +-{MAX_DECIMAL_EXPONENT}")
    return Fraction(text)


def check_element(el, name: str = "Q"):
    """Refuse an element of ``Q(s)`` whose degree or coefficients exceed the module's limits
    (:data:`MAX_DEGREE`, :data:`MAX_COEFF_BITS`); returns ``el``."""
    for part, poly in (("numerator", el.numer), ("denominator", el.denom)):
        deg = poly.degree()
        if deg > MAX_DEGREE:
            raise ParameterError(name, f"a {part} of degree {deg}", f"at most degree {MAX_DEGREE}")
        if _max_bits(poly) > MAX_COEFF_BITS:
            raise ParameterError(name, f"a {part} coefficient of over {MAX_COEFF_BITS} bits", f"coefficients of at most {MAX_COEFF_BITS} bits")
    return el


def parse_rational(text: str, name: str = "Q"):
    """The element of ``Q(s)`` that ``text`` denotes (grammar and limits in the module doc).

    Parameters
    ----------
    text : str
        For example ``"-(2*700**2*s + 700**3)/(s**3 + 1400*s**2 + 980000*s + 343e6)"``.
    name : str
        The entry's name in error messages (``"Q[0][1]"``).

    Raises
    ------
    ParameterError
        For anything outside the grammar or the limits; nothing in ``text`` is evaluated.
    """
    if not isinstance(text, str):
        raise ParameterError(name, text, "a string")
    if len(text) > MAX_TEXT:
        raise ParameterError(name, f"a text of {len(text)} characters", f"at most {MAX_TEXT} characters")
    return _Parser(text, name).parse()
