"""A newcomer's mistakes get one line and exit 2 before any work (issue 28): output paths
that cannot be written, a binary --gains file, sample counts past the study limit, and a
parameter repeated in --grid or --vary. Each case checks the exit status, the one
``copterlab: ...`` line and what is left on disk."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from typer.testing import CliRunner

from copterlab.cli import app
from copterlab.control.config import load_gains
from copterlab.errors import InputError
from copterlab.io import check_writable_parent
from copterlab.sim.studies.sweep import (
    MAX_STUDY_SAMPLES,
    check_study_size,
    parse_grid,
    parse_vary,
)

RUNNER = CliRunner()
PROC = "/proc/copterlab-test"  # nothing can be created under /proc, not even by root


def one_line(args: list[str]) -> str:
    """Run the CLI: exit 2, one ``copterlab:`` line on stderr, no traceback; the line."""
    r = RUNNER.invoke(app, args)
    assert r.exception is None or isinstance(r.exception, SystemExit), (args, r.exception)
    assert r.exit_code == 2, (args, r.exit_code, r.stderr)
    assert "Traceback" not in r.stderr, r.stderr
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("copterlab: "), (args, r.stderr)
    return lines[0]


def files_under(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


@pytest.fixture()
def afile(tmp_path: Path) -> Path:
    f = tmp_path / "afile"
    f.write_text("a regular file\n", encoding="utf-8")
    return f


# --- check_writable_parent ---------------------------------------------------------------
@pytest.mark.parametrize("out", [f"{PROC}/x", f"{PROC}/a/b/c", "/proc/x.parm"])
def test_a_path_under_proc_is_refused(out: str) -> None:
    # os.access says /proc is writable to root: the probe creates a file to know
    with pytest.raises(InputError, match=r"^--out: .*cannot create a file in /proc"):
        check_writable_parent(Path(out))


@pytest.mark.parametrize("below", ["sub", "a/b/c"])
def test_a_path_under_a_regular_file_is_refused(afile: Path, below: str) -> None:
    with pytest.raises(InputError, match=f"{afile} is not a folder"):
        check_writable_parent(afile / below, option="--report")
    assert afile.read_text(encoding="utf-8") == "a regular file\n"


def test_a_writable_place_passes_and_the_probe_leaves_nothing(tmp_path: Path) -> None:
    check_writable_parent(tmp_path / "new" / "deeper" / "run")
    check_writable_parent(tmp_path / "file.parm", kind="file")
    assert files_under(tmp_path) == []


def test_an_existing_output_of_the_other_kind_is_refused(tmp_path: Path, afile: Path) -> None:
    folder = tmp_path / "folder"
    folder.mkdir()
    with pytest.raises(InputError, match="exists and is not a folder"):
        check_writable_parent(afile, kind="folder")
    with pytest.raises(InputError, match="exists and is not a regular file"):
        check_writable_parent(folder, option="--params", kind="file")
    check_writable_parent(folder, kind="folder")  # replaced with --force: fine
    check_writable_parent(afile, kind="file")


def test_a_name_too_long_for_the_file_system_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="a name longer than"):
        check_writable_parent(tmp_path / ("x" * 300))
    with pytest.raises(InputError, match=r"cannot reach .* \(File name too long\)"):
        check_writable_parent(tmp_path / ("x" * 300) / "run")


# --- every command with an output option, before its work ---------------------------------
OUTPUT_COMMANDS = [
    (["fly", "hover", "--no-plots", "--out", "{}"], "--out"),
    (["simulate", "tricopter", "--duration", "1", "--out", "{}"], "--out"),
    (["step", "roll", "--out", "{}"], "--out"),
    (["endurance", "tricopter", "--out", "{}"], "--out"),
    (["montecarlo", "hover", "--n", "2", "--vary", "mass_kg=±1%", "--out", "{}"], "--out"),
    (["sweep", "hover", "--grid", "mass_kg=1:2:2", "--out", "{}"], "--out"),
    (["robustness", "hover", "--mass-scale", "1", "--inertia-scale", "1", "--out", "{}"],
     "--out"),
    (["paper", "all", "--out", "{}"], "--out"),
    (["sitl", "--out", "{}"], "--out"),
    (["sitl", "--params", "{}.parm"], "--params"),
    (["params", "export", "--airframe", "tricopter", "--format", "ardupilot", "--out",
      "{}.parm"], "--out"),
    (["export", "ulog", "RUN", "--out", "{}.ulg"], "--out"),
    (["identify", "ULOG", "--airframe", "tricopter", "--out", "{}.toml"], "--out"),
    (["identify", "ULOG", "--airframe", "tricopter", "--report", "{}.html"], "--report"),
    (["log", "compare", "ULOG", "--airframe", "tricopter", "--report", "{}.html"], "--report"),
]
ULOG = Path(__file__).resolve().parents[1] / "data" / "ulog" / "sample_px4_events.ulg"


@pytest.mark.parametrize("where", ["proc", "under_file"])
@pytest.mark.parametrize(("argv", "option"), OUTPUT_COMMANDS,
                         ids=[" ".join(a[:2]) + " " + o for a, o in OUTPUT_COMMANDS])
def test_an_output_that_cannot_be_written_is_one_line(tmp_path: Path, afile: Path,
                                                      monkeypatch, argv, option,
                                                      where) -> None:
    monkeypatch.chdir(tmp_path)  # a default runs/ folder would show
    run = tmp_path / "run"
    run.mkdir()
    base = f"{PROC}/x" if where == "proc" else f"{afile}/sub"
    args = [a.replace("{}", base) for a in argv]
    args = [str(run) if a == "RUN" else str(ULOG) if a == "ULOG" else a for a in args]
    line = one_line(args)
    assert line.startswith(f"copterlab: {option}: {base}"), line
    assert files_under(tmp_path) == ["afile", "run"]
    assert afile.read_text(encoding="utf-8") == "a regular file\n"


def test_fly_into_a_file_with_force_is_refused_before_the_flight(tmp_path: Path,
                                                                 afile: Path) -> None:
    line = one_line(["fly", "hover", "--no-plots", "--force", "--out", str(afile)])
    assert "exists and is not a folder" in line
    assert afile.read_text(encoding="utf-8") == "a regular file\n"


def test_params_export_into_a_folder_with_force_is_refused(tmp_path: Path) -> None:
    line = one_line(["params", "export", "--format", "px4", "--force", "--out",
                     str(tmp_path)])
    assert "exists and is not a regular file" in line


# --- a binary --gains file -----------------------------------------------------------------
def test_a_binary_gains_file_is_not_utf8_text(tmp_path: Path) -> None:
    g = tmp_path / "gains.toml"
    g.write_bytes(b"[rate.roll]\nkp = 1\n\xff\xfe\x00\x81")
    with pytest.raises(InputError, match=r"^--gains: .*gains\.toml: not UTF-8 text$"):
        load_gains("tricopter", g)
    line = one_line(["params", "export", "--format", "px4", "--gains", str(g)])
    assert line == f"copterlab: --gains: {g}: not UTF-8 text"
    line = one_line(["fly", "hover", "--no-plots", "--gains", str(g),
                     "--out", str(tmp_path / "run")])
    assert line.endswith("not UTF-8 text")
    assert files_under(tmp_path) == ["gains.toml"]


def test_a_gains_folder_is_not_a_regular_file(tmp_path: Path) -> None:
    line = one_line(["params", "export", "--format", "px4", "--gains", str(tmp_path)])
    assert line == f"copterlab: --gains: {tmp_path}: not a regular file"


# --- sample counts ---------------------------------------------------------------------------
def test_the_study_limit_is_one_number() -> None:
    check_study_size(MAX_STUDY_SAMPLES, "--n")  # at the limit: accepted
    with pytest.raises(InputError, match=f"^--n: {MAX_STUDY_SAMPLES + 1} flights is more "
                                         f"than the {MAX_STUDY_SAMPLES} one study"):
        check_study_size(MAX_STUDY_SAMPLES + 1, "--n")


def test_results_that_would_not_fit_in_memory_are_refused(monkeypatch) -> None:
    import copterlab.sim.loop.batch_plan as batch_plan

    monkeypatch.setattr(batch_plan, "available_memory_bytes", lambda: 1_000_000)
    with pytest.raises(InputError, match=r"^--grid: the results of 1000 flights need about "
                                         r".* of memory, more than the 1 MB available"):
        check_study_size(1000, "--grid")


@pytest.mark.parametrize(("args", "needle"), [
    (["montecarlo", "hover", "--airframe", "tricopter", "--n", "1000000000000",
      "--vary", "mass_kg=±10%"], "--n: 1000000000000 flights"),
    (["sweep", "hover", "--airframe", "tricopter", "--grid", "mass_kg=1:2:1000000000"],
     "--grid: 1000000000 flights"),
    (["sweep", "hover", "--grid", "mass_kg=1:2:1000", "--grid", "inertia_scale=0.5:2:1000"],
     "--grid: 1000000 flights"),
])
def test_a_study_past_the_limit_writes_nothing(tmp_path: Path, args, needle) -> None:
    out = tmp_path / "study"
    line = one_line([*args, "--out", str(out)])
    assert needle in line and f"the {MAX_STUDY_SAMPLES} one study may fly" in line
    assert not out.exists() and files_under(tmp_path) == []


def test_a_huge_grid_is_refused_before_its_values_are_made() -> None:
    # 1e15 values would be 8 PB: refused from the counts alone
    with pytest.raises(InputError, match="1000000000000000 flights"):
        parse_grid(["mass_kg=1:2:1000000000000000"])


def test_bench_study_samples_past_the_limit() -> None:
    line = one_line(["bench", "--study-samples", "1000000000000", "--no-cli", "--no-cold"])
    assert "--study-samples: 1000000000000 flights" in line


def test_bench_batch_past_the_memory() -> None:
    line = one_line(["bench", "--n-batch", "1000000000000", "--no-cli", "--no-studies",
                     "--no-cold"])
    assert line.startswith("copterlab: --n-batch: 1000000000000 vehicles need at least")


# --- repeated keys -------------------------------------------------------------------------
def test_a_repeated_grid_key_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="'mass_kg' is given more than once"):
        parse_grid(["mass_kg=1:2:3", "mass_kg=1:2:3"])
    line = one_line(["sweep", "hover", "--grid", "mass_kg=1:2:3", "--grid", "mass_kg=1:2:3",
                     "--out", str(tmp_path / "s")])
    assert line == "copterlab: --grid: 'mass_kg' is given more than once (one --grid a parameter)"
    assert files_under(tmp_path) == []


def test_a_repeated_vary_key_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="--vary: 'mass_kg' is given more than once"):
        parse_vary(["mass_kg=±10%", " mass_kg =±5%"])
    line = one_line(["montecarlo", "hover", "--n", "3", "--vary", "mass_kg=±10%",
                     "--vary", "mass_kg=±5%", "--out", str(tmp_path / "m")])
    assert "--vary: 'mass_kg' is given more than once" in line
    assert files_under(tmp_path) == []


def test_two_spellings_of_one_parameter_are_refused(tmp_path: Path) -> None:
    line = one_line(["montecarlo", "hover", "--n", "3",
                     "--vary", "servos.tail.rate_rad_s=±10%",
                     "--vary", "servos.tail.rate_max_rad_s=±5%", "--out", str(tmp_path / "m")])
    assert "'servos.tail.rate_max_rad_s' is given more than once" in line
    assert files_under(tmp_path) == []


def test_distinct_keys_pass() -> None:
    assert [k for k, _ in parse_grid(["mass_kg=1:2:2", "inertia_scale=1:2:2"])] == [
        "mass_kg", "inertia_scale"]
    assert len(parse_vary(["mass_kg=±1%", "inertia_scale=±1%"])) == 2


# --- a study folder's study.json that is not one --------------------------------------------
@pytest.mark.parametrize(("content", "needle"), [
    (b"\xff\xfe{}", "not UTF-8 text"),
    (b"{", "not readable JSON"),
    (b"[1, 2]", "expected a JSON object"),
    (b'{"airframe": "tricopter", "mission": "hover", "n": "x"}', "n: not a valid value"),
])
def test_replay_of_a_broken_study_json(tmp_path: Path, content: bytes, needle: str) -> None:
    (tmp_path / "study.json").write_bytes(content)
    line = one_line(["fly", "--replay", f"{tmp_path}:0", "--no-plots",
                     "--out", str(tmp_path / "run")])
    assert line.startswith(f"copterlab: --replay: {tmp_path / 'study.json'}: ") and needle in line
    assert os.listdir(tmp_path) == ["study.json"]


@pytest.mark.parametrize("args", [
    ["fly", "/dev/zero", "--no-plots"],
    ["airframe", "show", "/dev/zero"],
    ["fly", "hover", "--sensors", "/dev/zero", "--no-plots"],
    ["params", "import", "/dev/zero", "--airframe", "tricopter"],
    ["sitl", "--map", "/dev/zero", "--show-map"],
])
def test_an_endless_input_file_is_one_line(args: list[str]) -> None:
    """/dev/zero never ends: the readers stop at their size limit instead of reading until
    memory runs out."""
    r = RUNNER.invoke(app, args)
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "larger than 16 MB" in lines[0] and "/dev/zero" in lines[0]
