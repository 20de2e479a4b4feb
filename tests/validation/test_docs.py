"""The docs are tested: every fenced shell block (```bash, ```sh, ```console) and Python
block (```python) of README.md and docs/*.md runs as a new user would run it, and every
value the docs print is compared with what the command prints. docs/contributing.md
("Docs are tested") is the reader's version of the rules below.

* One test per block, named ``FILE:LINE`` (the line of the opening fence), so
  ``pytest tests/validation/test_docs.py -k 'cli.md'`` runs one page,
  ``pytest 'tests/validation/test_docs.py::test_doc_block[docs/cli.md:7]'`` one block.
* The blocks of one page run in one scratch folder (a copy of ``examples/``, a link to
  ``tests/``), in page order, as a reader follows the page: a block may use what an
  earlier block of its page wrote (``runs/hover``). A block selected alone first runs
  the page's earlier blocks.
* ``bash``/``sh``: the whole block under ``bash -e``. ``console``: each ``$ `` line
  (continued by a trailing ``\\``) is a command, the lines after it up to the next
  ``$ `` line are its output: each shown line must match a line the command printed
  (stdout and stderr), in order; lines left out (borders, titles) are allowed; the
  command exits 0, or N where its comment ends ``→ exit N``. A line
  matches when its words are the same and each number is within one unit of its last
  written digit (8.07 matches 8.06..8.08; values below 1e-12, round-off, match any
  value below 1e-12).
* ``pip install ...`` (and ``python -m pip install``) is not run: the package is
  installed; the rest of the line (``pip install . && copterlab fly``) is.
* ``python``: the venv's python runs the block; a statement whose comment holds ``→``
  (``a.saturated  # servo at −40° → ('yaw',)``) prints or gives the value after the
  arrow: its numbers (same count, same tolerance) and words, in order. Prose goes
  before the arrow. ``→ < 1e-3`` (also ``<=``, ``>``, ``>=``, ``≤``, ``≥``) is a bound.
* An HTML comment just above the fence changes that:
  ``<!-- doc-test: skip (reason) -->`` an illustration, not run;
  ``<!-- doc-test: needs NAME -->`` skipped, saying so, unless NAME is a program on PATH
  or an importable Python module; ``<!-- doc-test: slow-skip (reason) -->`` not run
  unless ``COPTERLAB_DOCS_ALL=1`` (blocks of more than a few minutes);
  ``<!-- doc-test: xfail (reason) -->`` must fail (strict: a pass fails the test);
  ``<!-- doc-test: continues -->`` a Python block run after the page's previous Python
  block, in the same interpreter (a fragment that uses its names).
"""

from __future__ import annotations

import importlib.util
import io
import json
import os
import re
import shutil
import subprocess
import sys
import tokenize
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOC_FILES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
SHELL = {"bash", "sh", "console"}
PYTHON = {"python"}
TIMEOUT_S = 300
KINDS = {"skip", "needs", "slow-skip", "xfail", "continues"}

FENCE = re.compile(r"^(\s*)(```+|~~~+)\s*([\w+-]*)")
MARK = re.compile(r"^\s*<!--\s*doc-test:\s*(.*?)\s*-->\s*$")
MARK_BODY = re.compile(r"^([\w-]+)\s*(.*)$")
# a number not inside a word (quad-x-f450, float64, v1.15 are words)
NUMBER = re.compile(r"(?<![\w.])[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?(?!\.?\w)")
WORD = re.compile(r"[A-Za-z_][\w-]*")
BOX = re.compile(r"[\u2500-\u257f]")  # rich's table borders
EXIT = re.compile(r"#.*→\s*exit\s+(\d+)\s*$")  # a console command's documented exit status
BOUND = re.compile(r"^\s*(<=|>=|<|>|≤|≥)\s*(\S+)\s*$")
PIP = re.compile(r"^\s*(?:sudo\s+)?(?:python3?\s+-m\s+)?pip3?\s+install\b[^&;|]*(?:&&|;)?\s*")


@dataclass
class Block:
    file: str  # relative to the repository root
    line: int  # 1-based line of the opening fence
    lang: str
    lines: list[str]  # the code, dedented to the fence
    marks: list[tuple[str, str]] = field(default_factory=list)

    @property
    def id(self) -> str:
        return f"{self.file}:{self.line}"

    def mark(self, kind: str) -> str | None:
        return next((arg for k, arg in self.marks if k == kind), None)


def parse_doc(path: Path) -> tuple[list[Block], list[str]]:
    """The fenced blocks of one Markdown file, and the problems of its doc-test comments
    (an unknown kind, a comment that is not just above a fence)."""
    rel = str(path.relative_to(ROOT))
    text = path.read_text(encoding="utf-8").split("\n")
    blocks: list[Block] = []
    problems: list[str] = []
    pending: list[tuple[int, str, str]] = []
    i = 0
    while i < len(text):
        m = FENCE.match(text[i])
        mark = MARK.match(text[i])
        if mark:
            body = MARK_BODY.match(mark.group(1))
            kind = body.group(1) if body else ""
            if kind not in KINDS:
                problems.append(f"{rel}:{i + 1}: unknown doc-test kind {mark.group(1)!r}")
            else:
                pending.append((i + 1, kind, body.group(2).strip("() ")))
            i += 1
            continue
        if not m:
            if text[i].strip() and pending:
                problems.append(f"{rel}:{pending[0][0]}: a doc-test comment must be just "
                                "above a fence")
                pending = []
            i += 1
            continue
        indent, ticks, lang = m.group(1), m.group(2), m.group(3)
        j = i + 1
        while j < len(text) and not re.match(rf"^\s*{re.escape(ticks)}\s*$", text[j]):
            j += 1
        code = [ln[len(indent):] if ln.startswith(indent) else ln.lstrip()
                for ln in text[i + 1:j]]
        blocks.append(Block(rel, i + 1, lang, code, [(k, a) for _, k, a in pending]))
        pending = []
        i = j + 1
    return blocks, problems


def all_blocks() -> list[Block]:
    return [b for p in DOC_FILES for b in parse_doc(p)[0]]


RUNNABLE = [b for b in all_blocks() if b.lang in SHELL | PYTHON]


# ---- comparing what the docs show with what the commands print ----------------------

def _normal(s: str) -> str:
    return s.replace("\u2212", "-").replace("\u2009", " ")


def _unit(literal: str) -> float:
    """One unit of the last written digit of a number literal."""
    mant, _, exp = literal.lower().lstrip("+-").partition("e")
    decimals = len(mant.partition(".")[2])
    return 10.0 ** (int(exp or 0) - decimals)


def number_matches(expected: str, actual: float) -> bool:
    e = float(expected)
    if abs(e) < 1e-12:
        return abs(actual) < 1e-12 or abs(actual - e) <= _unit(expected)
    return abs(actual - e) <= _unit(expected) * (1 + 1e-9)


def _template(line: str) -> tuple[str, list[str]]:
    line = BOX.sub(" ", _normal(line))
    nums = NUMBER.findall(line)
    return " ".join(NUMBER.sub("#", line).split()), nums


def line_matches(expected: str, actual: str) -> bool:
    """Same words and punctuation, each number within one unit of its last digit."""
    te, ne = _template(expected)
    ta, na = _template(actual)
    return te == ta and all(number_matches(e, float(a)) for e, a in zip(ne, na, strict=True))


def output_mismatch(expected: list[str], actual: str) -> str | None:
    """None if every non-blank expected line matches an output line, in order; else what
    is missing and the output line most like it."""
    out = [ln for ln in _normal(actual).splitlines() if BOX.sub("", ln).strip()]
    k = 0
    for want in (ln for ln in expected if ln.strip()):
        while k < len(out) and not line_matches(want, out[k]):
            k += 1
        if k == len(out):
            first = want.split()[0] if want.split() else ""
            near = [ln for ln in out if ln.split()[:1] == [first]
                    or BOX.sub(" ", ln).split()[:1] == [first]]
            return (f"documented line not printed: {want.strip()!r}\n"
                    f"printed: {near[0].strip() if near else '(no such line)'!r}")
        k += 1
    return None


def value_mismatch(expected: str, actual: str) -> str | None:
    """A ``# → VALUE`` comment against what the statement printed or gave."""
    expected, actual = _normal(expected), _normal(actual)
    nums_a = [float(x) for x in NUMBER.findall(actual)]
    bound = BOUND.match(expected)
    if bound:
        op, limit = bound.group(1), float(bound.group(2))
        if len(nums_a) != 1:
            return f"a bound needs one number, got {actual!r}"
        v = nums_a[0]
        ok = {"<": v < limit, ">": v > limit, "<=": v <= limit, "≤": v <= limit,
              ">=": v >= limit, "≥": v >= limit}[op]
        return None if ok else f"{v} is not {op} {limit}"
    ne = NUMBER.findall(expected)
    if len(ne) != len(nums_a) or not all(
            number_matches(e, a) for e, a in zip(ne, nums_a, strict=True)):
        return f"documented {expected.strip()!r}, got {actual.strip()!r}"
    words_a = iter(WORD.findall(NUMBER.sub(" ", actual)))
    missing = [w for w in WORD.findall(NUMBER.sub(" ", expected)) if w not in words_a]
    return f"documented {expected.strip()!r}, got {actual.strip()!r}" if missing else None


# ---- running a block ---------------------------------------------------------------

def _env() -> dict[str, str]:
    env = dict(os.environ, COLUMNS="200", MPLBACKEND="Agg")
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    return env


def strip_pip(line: str) -> str:
    """``pip install X && rest`` → ``rest``: the package under test is installed."""
    return PIP.sub("", line) if PIP.match(line) else line


def _run(cmd: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, cwd=cwd, env=_env(), capture_output=True, text=True,
                          timeout=TIMEOUT_S, stdin=subprocess.DEVNULL)


def _tail(p: subprocess.CompletedProcess) -> str:
    return f"exit {p.returncode}\n{(p.stdout + p.stderr)[-4000:]}"


def console_commands(block: Block) -> list[tuple[str, list[str]]]:
    cmds: list[tuple[str, list[str]]] = []
    cont = False
    for ln in block.lines:
        if cont:
            cmds[-1] = (cmds[-1][0] + "\n" + ln, cmds[-1][1])
        elif ln.startswith("$ "):
            cmds.append((ln[2:], []))
        elif cmds:
            cmds[-1][1].append(ln)
        elif ln.strip():
            raise AssertionError(f"{block.id}: output before the first '$ ' command")
        cont = bool(cmds) and not cmds[-1][1] and ln.rstrip().endswith("\\")
    return cmds


def run_shell(block: Block, cwd: Path) -> str | None:
    if block.lang == "console":
        for cmd, expected in console_commands(block):
            script = "\n".join(strip_pip(ln) for ln in cmd.split("\n"))
            if not script.strip():
                continue
            exit_m = EXIT.search(cmd.split("\n")[-1])
            want = int(exit_m.group(1)) if exit_m else 0
            p = _run(["bash", "-c", script], cwd)
            if p.returncode != want:
                return f"$ {cmd}\nexit status {p.returncode}, documented {want}\n{_tail(p)}"
            bad = output_mismatch(expected, p.stdout + p.stderr)
            if bad:
                return f"$ {cmd}\n{bad}"
        return None
    assert not any("→" in ln for ln in block.lines), (
        f"{block.id}: a value in a shell comment is not checked; show the output in a "
        "console block")
    script = cwd / f"doc_{block.line}.sh"
    script.write_text("\n".join(strip_pip(ln) for ln in block.lines) + "\n")
    p = _run(["bash", "-e", str(script)], cwd)
    return None if p.returncode == 0 else _tail(p)


DRIVER = r"""
import ast, contextlib, io, json, sys
src_path, out_path, checks = sys.argv[1], sys.argv[2], set(json.loads(sys.argv[3]))
name = sys.argv[4]
tree = ast.parse(open(src_path, encoding="utf-8").read(), name)
ns = {"__name__": "__main__"}
got = {}
for node in tree.body:
    hit = [n for n in range(node.lineno, node.end_lineno + 1) if n in checks]
    if not hit:
        exec(compile(ast.Module([node], []), name, "exec"), ns)
        continue
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        if isinstance(node, ast.Expr):
            val = eval(compile(ast.Expression(node.value), name, "eval"), ns)
        elif isinstance(node, ast.Assign) and len(node.targets) == 1 \
                and isinstance(node.targets[0], ast.Name):
            exec(compile(ast.Module([node], []), name, "exec"), ns)
            val = ns[node.targets[0].id]
        else:
            raise SystemExit(f"{name}:{hit[0]}: a '# →' comment on a statement with no value")
    sys.stdout.write(buf.getvalue())
    got[hit[0]] = buf.getvalue() + ("" if val is None else repr(val))
json.dump(got, open(out_path, "w", encoding="utf-8"))
"""


def arrow_checks(source: str) -> dict[int, str]:
    """Line → the text after the last ``→`` of its comment (the value it shows)."""
    found = {}
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT and "→" in tok.string:
            found[tok.start[0]] = tok.string.rsplit("→", 1)[1].strip()
    return found


def run_python(block: Block, chain: list[Block], cwd: Path) -> str | None:
    # every block at its own doc lines, so tracebacks and checks name the doc's line
    src = [""] * (block.line + len(block.lines) + 1)
    for b in [*chain, block]:
        src[b.line:b.line + len(b.lines)] = b.lines
    source = "\n".join(src) + "\n"
    checks = {n: v for n, v in arrow_checks(source).items() if n > block.line}
    path, out = cwd / f"doc_{block.line}.py", cwd / f"doc_{block.line}.json"
    path.write_text(source, encoding="utf-8")
    p = _run([sys.executable, "-c", DRIVER, str(path), str(out), json.dumps(list(checks)),
              block.file], cwd)
    if p.returncode != 0:
        return _tail(p)
    got = {int(k): v for k, v in json.loads(out.read_text(encoding="utf-8")).items()}
    for n, want in checks.items():
        bad = value_mismatch(want, got.get(n, "")) if n in got else "not evaluated"
        if bad:
            return f"{block.file}:{n}: {bad}"
    return None


class Page:
    """One doc page's scratch folder and what has run in it."""

    def __init__(self, folder: Path):
        self.folder = folder
        shutil.copytree(ROOT / "examples", folder / "examples")
        (folder / "tests").symlink_to(ROOT / "tests")
        (folder / "benchmarks").symlink_to(ROOT / "benchmarks")
        self.done: dict[int, str | None] = {}


_PAGES: dict[str, Page] = {}


def _available(name: str) -> bool:
    if shutil.which(name, path=_env()["PATH"]):
        return True
    try:
        return name.isidentifier() and importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):
        return False


def skip_reason(block: Block) -> str | None:
    if block.mark("skip") is not None:
        return f"illustration: {block.mark('skip')}"
    need = block.mark("needs")
    if need is not None and not _available(need.split()[0]):
        return f"needs {need}, which is not installed here"
    if block.mark("slow-skip") is not None and os.environ.get("COPTERLAB_DOCS_ALL") != "1":
        return f"slow (COPTERLAB_DOCS_ALL=1 runs it): {block.mark('slow-skip')}"
    return None


def run_block(block: Block, page: Page) -> str | None:
    """Run a block (after the page's earlier blocks, once each): None, or the failure."""
    if block.line in page.done:
        return page.done[block.line]
    same = [b for b in RUNNABLE if b.file == block.file and b.line < block.line]
    for b in same:
        if skip_reason(b) is None and b.line not in page.done:
            run_block(b, page)
    if block.lang in PYTHON:
        chain: list[Block] = []
        b = block
        while b.mark("continues") is not None:
            prev = [x for x in same if x.lang in PYTHON and x.line < b.line]
            assert prev, f"{b.id}: 'continues' with no Python block before it"
            b = prev[-1]
            chain.insert(0, b)
        result = run_python(block, chain, page.folder)
    else:
        result = run_shell(block, page.folder)
    page.done[block.line] = result
    return result


@pytest.mark.slow
@pytest.mark.parametrize("block", RUNNABLE, ids=[b.id for b in RUNNABLE])
def test_doc_block(block: Block, tmp_path_factory):
    reason = skip_reason(block)
    if reason:
        pytest.skip(reason)
    if block.file not in _PAGES:
        _PAGES[block.file] = Page(tmp_path_factory.mktemp(Path(block.file).stem))
    failure = run_block(block, _PAGES[block.file])
    xfail = block.mark("xfail")
    if xfail is not None:
        assert failure is not None, f"{block.id} passes: remove its xfail marker ({xfail})"
        pytest.xfail(xfail)
    assert failure is None, f"{block.id}:\n{failure}"


# ---- Markdown tables computed from the library -------------------------------------

def md_table(path: Path, header: str) -> list[list[str]]:
    """The body rows (cells stripped) of the Markdown table whose header row starts so."""
    lines = path.read_text(encoding="utf-8").split("\n")
    start = next(i for i, ln in enumerate(lines) if ln.startswith(header))
    rows = []
    for ln in lines[start + 2:]:
        if not ln.startswith("|"):
            break
        rows.append([c.strip() for c in ln.strip().strip("|").split("|")])
    return rows


def _cell_mismatch(where: str, cell: str, values: list[float | None]) -> str | None:
    """A cell ``a`` or ``a → b`` against its computed values (None or inf: ``∞``)."""
    shown = [c.strip() for c in _normal(cell).split("→")]
    if len(shown) != len(values):
        return f"{where}: {cell!r} shows {len(shown)} values, computed {values}"
    for s, v in zip(shown, values, strict=True):
        inf = v is None or v == float("inf")
        if (s == "∞") != inf or (not inf and not number_matches(s, v)):
            return f"{where}: documented {s}, computed {v}"
    return None


@pytest.mark.slow
def test_params_md_margin_tables():
    """docs/params.md's two margin tables: the shipped gains with the rate D on the
    measurement and on the error, and the shipped gains beside ArduPilot's default
    tricopter parameters (the canonical, aero-on model)."""
    from dataclasses import replace

    from copterlab.airframe import load_airframe
    from copterlab.control.config import load_gains
    from copterlab.control.params import import_params
    from copterlab.sim.analyses.margins import loop_margins

    doc = ROOT / "docs" / "params.md"
    keys = ("phase_margin_deg", "gain_crossover_rad_s", "gain_margin_db")
    problems = []
    computed: dict[str, tuple[dict, dict]] = {}
    for name, loop, pm_m, pm_e, wc, gm in md_table(doc, "| airframe | loop | PM °, D on"):
        if name not in computed:
            a = load_airframe(name)
            g = load_gains(a)
            on_error = replace(g, rate=tuple(replace(p, setpoint_weight_d=1.0) for p in g.rate))
            computed[name] = tuple({m["loop"]: m for m in loop_margins(a, gains=gg)}
                                   for gg in (g, on_error))
        m, e = (c[loop] for c in computed[name])
        for cell, vals in ((pm_m, [m[keys[0]]]), (pm_e, [e[keys[0]]]),
                           (wc, [m[keys[1]], e[keys[1]]]), (gm, [m[keys[2]], e[keys[2]]])):
            problems.append(_cell_mismatch(f"{name} {loop}", cell, vals))
    a = load_airframe("tricopter")
    data = ROOT / "tests" / "data" / "ardupilot"
    ap_gains = import_params(a, [data / "copter.parm", data / "copter-tri.parm"]).gains
    shipped = {m["loop"]: m for m in loop_margins(a, gains=load_gains(a))}
    ap = {m["loop"]: m for m in loop_margins(a, gains=ap_gains)}
    rows = md_table(doc, "| loop | shipped: GM dB")
    assert [r[0] for r in rows] == list(shipped)
    for loop, *cells in rows:
        s, d = shipped[loop], ap[loop]
        want = [s["gain_margin_db"], s["phase_margin_deg"], s["gain_crossover_rad_s"],
                d["gain_margin_db"], d["gain_reduction_margin_db"], d["phase_margin_deg"],
                d["delay_margin_s"], d["gain_crossover_rad_s"]]
        problems += [_cell_mismatch(f"tricopter {loop}", c, [v]) for c, v in zip(cells, want,
                                                                                 strict=True)]
    problems = [p for p in problems if p]
    assert not problems, "docs/params.md:\n" + "\n".join(problems)


# ---- the quick tier: the conventions themselves -------------------------------------

def test_doc_test_comments_are_well_formed():
    problems = [p for f in DOC_FILES for p in parse_doc(f)[1]]
    for b in all_blocks():
        if b.marks and b.lang not in SHELL | PYTHON:
            problems.append(f"{b.id}: a doc-test comment above a ```{b.lang} block, not run")
        if b.mark("continues") is not None and b.lang not in PYTHON:
            problems.append(f"{b.id}: 'continues' is for Python blocks")
    assert not problems, "\n".join(problems)


def test_command_blocks_are_labelled():
    """A fence with no language that shows a command would not be run: label it
    (```console or ```bash to run it, ```text for a synopsis with [OPTIONS])."""
    bad = [b.id for b in all_blocks() if not b.lang
           and any(ln.startswith(("$ ", "copterlab ", "python ")) for ln in b.lines)]
    assert not bad, f"label these blocks: {bad}"


def test_the_comparison_rejects_what_it_should():
    assert number_matches("8.07", 8.0749) and number_matches("8.07", 8.061)
    assert not number_matches("8.07", 8.0811) and not number_matches("1304", 1528.0)
    assert number_matches("2.04e-15", 7e-16) and not number_matches("2.04e-15", 1e-9)
    assert number_matches("4.0026e-06", 4.00265e-06) and not number_matches("4.0026e-06", 4.0e-6)
    assert line_matches(" rate_roll   36.2   -13.5", "│ rate_roll │ 36.2 │ −13.5 │")
    assert not line_matches(" rate_roll   36.2   -13.5", "│ rate_roll │ 36.3 │ -17.0 │")
    assert not line_matches(" rate_roll   36.2", "│ rate_pitch │ 36.2 │")
    assert output_mismatch(["a 1", "b 2"], "title\n a 1\n x\n b 2.4\n") is None
    assert output_mismatch(["b 2", "a 1"], "a 1\nb 2\n") is not None  # order counts
    assert value_mismatch("(892.8, 950.4)", "array([892.81, 950.39])") is None
    assert value_mismatch("(892.8, 950.4)", "array([892.81, 950.39, 1.0])") is not None
    assert value_mismatch("completed True", "completed False") is not None
    assert value_mismatch("< 1e-3", "0.0004") is None
    assert value_mismatch("< 1e-3", "0.002") is not None
    assert value_mismatch("−18.35", "np.float64(-18.351)") is None
    assert strip_pip("pip install . && copterlab fly") == "copterlab fly"
    assert strip_pip("pip install 'copterlab[rl]'  # gymnasium") == ""
    assert strip_pip("copterlab fly") == "copterlab fly"
    assert EXIT.search("copterlab fly path   # EKF; fails → exit 1").group(1) == "1"
    assert EXIT.search("copterlab fly path   # exit 1 → ok") is None
