"""User text that becomes a rational function of s is parsed, never evaluated, and bounded.

Issue: a --q-file entry ``__import__('os').system(...)`` ran the command (sympify is eval),
and ``1/(s+1)**100000``, ``10**10**8``, ``/dev/zero`` hung or took gigabytes.  The parser of
:mod:`qbilateral.design._exprparse` is checked here against sympy expressions built directly
from the same expression trees (no text involved), and every limit against a timer.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from fractions import Fraction

import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from qbilateral._errors import ParameterError
from qbilateral.design import _rational as R
from qbilateral.design._exprparse import MAX_COEFF_BITS, MAX_DEGREE, MAX_TEXT, parse_rational

PAYLOADS = [
    "__import__('os').system('touch {marker}')",
    "eval(\"__import__('os').system('touch {marker}')\")",
    "(lambda: __import__('os').system('touch {marker}'))()",
    "s.__class__.__init__.__globals__",
    "getattr(s, 'func')",
    "Symbol('x')",
    "exp(s)",
    "1 if s else 0",
    "[s, 1]",
    "s; import os",
    "s @ s",
    "x",
    "S(1)/3",
    "s**s",
    "s**(1/2)",
    "2**0.5",
    "1e",
    "0x10",
    "1_000",
]


def _cli(*args, timeout=60):
    return subprocess.run([sys.executable, "-m", "qbilateral", *args], capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("payload", PAYLOADS)
def test_code_in_a_q_entry_is_refused_without_running(payload, tmp_path, monkeypatch):
    marker = tmp_path / "ran"
    text = payload.format(marker=marker)

    def no_sympify(*a, **k):  # the text must never reach sympy's parser
        raise AssertionError("sympify was called on user text")

    import sympy.parsing.sympy_parser as parser

    monkeypatch.setattr(sp, "sympify", no_sympify)
    monkeypatch.setattr(parser, "parse_expr", no_sympify)
    with pytest.raises(ParameterError) as exc:
        R.from_expr(text, "Q[0][0]")
    assert "Q[0][0] must be a rational function of s" in str(exc.value)
    assert not marker.exists()


def test_a_q_file_with_code_exits_2_and_runs_nothing(tmp_path):
    marker = tmp_path / "ran"
    q = tmp_path / "q.json"
    q.write_text(json.dumps({"Q": [[f"__import__('os').system('touch {marker}')", "0"], ["0", "0"]]}))
    for cmd in (["design", "2ch-mimo"], ["analyze", "2ch-mimo", "--no-grid"], ["export", "2ch-mimo", "--out", str(tmp_path / "e")]):
        r = _cli(*cmd, "--q-file", str(q))
        assert r.returncode == 2, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
        assert "Q[0][0] must be a rational function of s" in r.stderr
        assert not marker.exists()
    assert not (tmp_path / "e").exists()


@pytest.mark.parametrize(
    "text, rule",
    [
        ("1/(s+1)**100000", "larger than"),
        ("10**10**8", "chained powers"),
        ("(s+1)**20*(s+1)**20", f"at most degree {MAX_DEGREE}"),
        ("1/(s+1)**25", "larger than"),
        ("(" + "9" * 40 + ")**24*(" + "9" * 40 + ")**24", f"{MAX_COEFF_BITS} bits"),
        ("1e301*s", "decimal exponent"),
        ("1" * 41, "more than 40 digits"),
        ("(" * 70 + "s" + ")" * 70, "nesting deeper"),
        ("-" * 200 + "s", "nesting deeper"),
        ("s+" * (MAX_TEXT // 2) + "s", "characters"),
        ("1/(s-s)", "division by zero"),
        ("0**-1", "negative power"),
        ("", "empty"),
    ],
)
def test_limits_refuse_before_the_work(text, rule):
    t0 = time.perf_counter()
    with pytest.raises(ParameterError) as exc:
        parse_rational(text, "Q")
    assert rule in str(exc.value)
    # before any algebra: the unguarded parser took from seconds to hours on these; 2 s
    # leaves a slow CI host room (0.67 s was seen on a throttled VM)
    assert time.perf_counter() - t0 < 2.0
    assert len(str(exc.value)) < 400  # a long text is shortened in the message


@pytest.mark.parametrize(
    "content, rule",
    [
        ('{"Q": [["1/(s+1)**100000", "0"], ["0", "0"]]}', "larger than"),
        ('{"Q": [["10**10**8", "0"], ["0", "0"]]}', "chained powers"),
        ("[" * 100000 + "]" * 100000, "JSON nested less deeply"),
        ('{"Q": 5}', "square matrix"),
        ('{"Q": [[true, 0], [0, 0]]}', "a string, a number"),
        ('{"Q": [[{"num": [1], "den": [1, 1], "x": 1}, 0], [0, 0]]}', '"num" and "den"'),
        ('{"Q": [[{"num": 5, "den": [1, 1]}, 0], [0, 0]]}', "a list of coefficients"),
        ('{"Q": [[{"num": [true], "den": [1, 1]}, 0], [0, 0]]}', "not a boolean"),
        ('{"Q": [[{"num": [1], "den": ' + json.dumps([1] * 30) + '}, 0], [0, 0]]}', "coefficients"),
        ('{"Q": [[{"num": [' + "9" * 2000 + '], "den": [1, 1]}, 0], [0, 0]]}', "bits"),
        ('{"Q": [[{"num": ["nan"], "den": [1, 1]}, 0], [0, 0]]}', "rational function of s"),
        ('{"Q": [[{"num": [NaN], "den": [1, 1]}, 0], [0, 0]]}', "finite"),
    ],
)
def test_bad_q_files_exit_2_quickly(tmp_path, content, rule, capsys):
    from qbilateral.cli import main

    q = tmp_path / "q.json"
    q.write_text(content)
    t0 = time.perf_counter()
    rc = main(["design", "2ch-mimo", "--q-file", str(q)])
    err = capsys.readouterr().err
    assert time.perf_counter() - t0 < 5
    assert rc == 2, err
    assert len(err.strip().splitlines()) == 1 and rule in err, err


def test_the_issue_examples_do_not_hang_the_cli(tmp_path):
    """In a child process with a time limit: before the parser, these ran for minutes."""
    q = tmp_path / "q.json"
    for entry in ("1/(s+1)**100000", "10**10**8"):
        q.write_text(json.dumps({"Q": [[entry, "0"], ["0", "0"]]}))
        r = _cli("design", "2ch-mimo", "--q-file", str(q), timeout=30)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_special_and_large_files_are_refused_before_reading(tmp_path):
    big = tmp_path / "big.json"
    with open(big, "w") as f:
        f.write('{"Q": "' + " " * (2 << 20) + '"}')
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)  # opening a FIFO without a writer would block forever
    for path, rule in (("/dev/zero", "regular file (not a character device)"), (str(fifo), "regular file (not a FIFO)"),
                       (str(tmp_path), "regular file (not a directory)"), (str(big), "at most 1048576 bytes"),
                       (str(tmp_path / "missing.json"), "readable file")):  # fmt: skip
        r = _cli("design", "2ch-mimo", "--q-file", path, timeout=30)
        assert r.returncode == 2 and rule in r.stderr, (path, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "text, value",
    [("5.1e-5", Fraction(51, 1000000)), ("1E3", Fraction(1000)), (".5", Fraction(1, 2)), ("7.", Fraction(7)),
     ("0.1", Fraction(1, 10)), ("1e-300", Fraction(1, 10**300)), ("2^3", Fraction(8)), ("2**-2", Fraction(1, 4)),
     ("-(-3)", Fraction(3)), ("+4/-2", Fraction(-2)), ("2**(-1)", Fraction(1, 2))],
)  # fmt: skip
def test_numbers_are_the_exact_decimals_typed(text, value):
    el = parse_rational(text)
    assert el.denom.degree() <= 0 and el.numer.degree() <= 0
    assert Fraction(str(R.FIELD.to_sympy(el))) == value


def test_the_paper_filter_as_text_equals_the_preset_filter():
    from qbilateral.design import lowpass

    text = "(2*700**2*s + 700**3)/(s**3 + 2*700*s**2 + 2*700**2*s + 700**3)"
    assert parse_rational(text) == lowpass(700.0, 3, 2)


# ---- the parser against sympy on random expression trees (built without any text) ----

_leaf = st.one_of(
    st.just(("s",)),
    st.integers(0, 10**6).map(lambda n: ("int", n)),
    st.tuples(st.integers(0, 9999), st.integers(-6, 6)).map(lambda t: ("dec", t[0], t[1])),
)


def _tree(children):
    return st.one_of(
        st.tuples(st.sampled_from(["+", "-", "*", "/"]), children, children),
        st.tuples(st.just("neg"), children),
        st.tuples(st.just("pow"), children, st.integers(-3, 3)),
    )


_trees = st.recursive(_leaf, _tree, max_leaves=8)


def _text(t) -> str:
    k = t[0]
    if k == "s":
        return "s"
    if k == "int":
        return str(t[1])
    if k == "dec":
        return f"{t[1]}e{t[2]}"
    if k == "neg":
        return f"-({_text(t[1])})"
    if k == "pow":
        return f"({_text(t[1])})**{t[2]}" if t[2] >= 0 else f"({_text(t[1])})**({t[2]})"
    return f"({_text(t[1])}){k}({_text(t[2])})"


def _sympy(t):
    k = t[0]
    if k == "s":
        return R.s
    if k == "int":
        return sp.Integer(t[1])
    if k == "dec":
        return sp.Integer(t[1]) * sp.Rational(10) ** t[2]
    if k == "neg":
        return -_sympy(t[1])
    if k == "pow":
        return _sympy(t[1]) ** t[2]
    a, b = _sympy(t[1]), _sympy(t[2])
    return {"+": a + b, "-": a - b, "*": a * b, "/": a / b if b != 0 else sp.zoo}[k]


@settings(max_examples=300, deadline=None)
@given(_trees)
def test_parser_agrees_with_sympy_on_random_trees(tree):
    expected = _sympy(tree)
    text = _text(tree)
    if expected.has(sp.zoo, sp.nan, sp.oo) or _has_zero_division(tree):
        with pytest.raises(ParameterError):
            parse_rational(text)
        return
    try:
        got = parse_rational(text)
    except ParameterError as exc:  # only the stated limits may refuse a well-formed tree
        assert "degree" in str(exc) or "bits" in str(exc)
        return
    ref = R.FIELD.from_sympy(sp.together(expected))  # sympy may leave a sign in the denominator
    assert got.numer * ref.denom == ref.numer * got.denom


def _has_zero_division(t) -> bool:
    k = t[0]
    if k in ("s", "int", "dec"):
        return False
    if k == "neg":
        return _has_zero_division(t[1])
    if k == "pow":
        return _has_zero_division(t[1]) or (t[2] < 0 and sp.simplify(_sympy(t[1])) == 0)
    if _has_zero_division(t[1]) or _has_zero_division(t[2]):
        return True
    return k == "/" and sp.simplify(_sympy(t[2])) == 0


def test_a_q_within_the_static_limits_is_stopped_by_the_work_budget(tmp_path):
    """Random 20-digit coefficients in an 8th-order 2x2 Q pass every static limit but take
    about 7 s of exact algebra on python-flint (10-digit ones in a 4th-order Q, which took
    half a minute on sympy's domains, now finish within a second): the CLI's work budget
    stops them with exit 2."""
    import random

    rnd = random.Random(1)
    poly = lambda n: [rnd.randint(10**19, 10**20) for _ in range(n + 1)]  # noqa: E731
    entry = lambda: {"num": poly(4), "den": poly(8)}  # noqa: E731
    q = tmp_path / "q.json"
    q.write_text(json.dumps({"Q": [[entry(), entry()], [entry(), entry()]]}))
    env = dict(os.environ, QBILATERAL_WORK_BUDGET_S="1")
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "qbilateral", "design", "2ch-mimo", "--q-file", str(q)],
                       capture_output=True, text=True, timeout=60, env=env)  # fmt: skip
    assert time.perf_counter() - t0 < 15
    assert r.returncode == 2 and "work budget of 1 s" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_the_work_budget_refuses_a_bad_setting(monkeypatch):
    from qbilateral._budget import budget_seconds

    for bad in ("abc", "-1", "1e9", "nan"):
        monkeypatch.setenv("QBILATERAL_WORK_BUDGET_S", bad)
        with pytest.raises(ParameterError, match="QBILATERAL_WORK_BUDGET_S"):
            budget_seconds()
    monkeypatch.setenv("QBILATERAL_WORK_BUDGET_S", "0")
    assert budget_seconds() == 0


_SWALLOWING_BODY = """
import sys, time
from qbilateral._budget import work_budget
from qbilateral._io import staged_output_dir
with staged_output_dir(sys.argv[1], "plot") as stage:
    (stage / "partial.png").write_text("x")
    with work_budget("q-file", "q.json", seconds=0.5, exit_prog="qbilateral design"):
        t0 = time.monotonic()
        while time.monotonic() - t0 < 30:  # like a compiled call that ignores the alarm's
            try:                            # exception (an extension swallowing it)
                time.sleep(0.02)
            except BaseException:
                pass
print("not stopped")
"""


def test_the_hard_deadline_ends_work_the_alarm_cannot_stop(tmp_path):
    """Work that outlasts the alarm (one compiled call: a python-flint product of a large
    Q ran 20 s past a 10 s budget) is ended by the command line's hard deadline: exit 2,
    the one-line error, no output set or staging directory left behind."""
    out = tmp_path / "plots"
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", _SWALLOWING_BODY, str(out)], capture_output=True, text=True, timeout=60)
    assert time.perf_counter() - t0 < 15  # the body alone runs 30 s
    assert r.returncode == 2 and "not stopped" not in r.stdout, (r.returncode, r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("qbilateral design: error: q-file must be a design whose exact")
    assert "work budget of 0.5 s" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no set, no .plots.staging.*
