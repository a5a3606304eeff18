"""Every file a doc or docstring names exists: it ships in the repository, or the product writes it, or it
is a cited file of another project (listed below with the project).

Docs are the Markdown pages (README.md, docs/, msg_docs/, config/); docstrings are those of every module,
class and function of the package, the tests and the scripts. A reference is a token ending in a file
extension (``msg_docs/grid.md``, ``graph/scenario.py``, ``rotor.yaml``, ``../vehicles/f450.yaml``); it
resolves when a file of the repository has that path as its trailing components (leading ``../`` dropped,
as config files name their siblings). Placeholders (``PLAN.json``, ``case_NNNNN.json``, ``<file>.yaml``)
are not references.
"""
import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SKIP_DIRS = {".venv", ".git", "runs", "__pycache__", "build", "install", "log", ".eggs"}

#: files the product writes (each must appear literally in the package source, i.e. really be written)
OUTPUTS = {"metadata.yaml", "metrics.json", "report.html", "compare.json", "compare.html", "run_info.json",
           "timeseries.npz", "timeseries.csv", "Cp_Ct_Cq.txt", "cp_ct_cq.csv", "harmonics_currents.csv",
           "harmonics.json", "args.json", "wind_field.json", "campaign.json", "summary.json"}
#: families of written names with a value in them (pattern -> the literal the writing code contains)
OUTPUT_FAMILIES = {r"timeseries_v\d+(\.\d+)?\.npz": "timeseries_v", r"stats/\w+\.json": '"stats"'}
#: files of other projects that docs cite (name -> project)
CITED = {
    "test/test_ccblade.py": "WISDEM/CCBlade (its NREL 5-MW regression test)",
    "utilities.py": "ROSCO toolbox (Cp_Ct_Cq reader)",
    "Cp_Ct_Cq.NREL5MW.txt": "ROSCO (its NREL 5-MW performance table)",
    "NREL5MW_Oper_Onshore_Rigid_Discon.csv": "welib (OpenFAST rigid-rotor operating points)",
    "data/NREL5MW/NREL5MW_Oper_Onshore_Rigid_Discon.csv": "welib",
    "post_process.m": "the source documents' MATLAB post-processing",
    "igrf14coeffs.txt": "IAGA IGRF-14 coefficient file",
    "imu.yaml": "Kalibr (IMU noise file)",
    "sim_vehicle.py": "ArduPilot (its SITL launcher)",
}
EXTENSIONS = "md|py|yaml|yml|json|txt|csv|dat|cfg|xml|toml|npz|mcap|html|m|sh"
REFERENCE = re.compile(r"(?<![\w/.<>{}*$-])((?:\.\./|\./)*(?:[\w.-]+/)*[\w-]+(?:\.[\w-]+)*\.(?:" + EXTENSIONS + r"))\b")


def placeholder(name: str) -> bool:
    """``PLAN.json``, ``OUT/cases/case_NNNNN.json``, ``timeseries_vWW.WW.npz``: names a user or a run fills in."""
    return any(re.fullmatch(r"[A-Z_]+", part.split(".")[0]) or "NNN" in part or "WW" in part
               for part in name.split("/"))


def repository_files() -> list[str]:
    out = []
    for p in ROOT.rglob("*"):
        if p.is_file() and not SKIP_DIRS & set(p.relative_to(ROOT).parts):
            out.append(p.relative_to(ROOT).as_posix())
    return out


def documents():
    """(file, text) of every doc page and every docstring."""
    pages = [*ROOT.glob("*.md"), *(ROOT / "docs").glob("*.md"), *(ROOT / "msg_docs").glob("*.md"),
             *(ROOT / "config").rglob("*.md")]
    for p in sorted(pages):
        yield p, p.read_text(encoding="utf-8")
    sources = [*(ROOT / "flightwind_ros").rglob("*.py"), *(ROOT / "test").glob("*.py")]
    sources += [p for p in (ROOT / "scripts").glob("*") if p.is_file() and "python" in p.read_text(
        encoding="utf-8", errors="replace")[:300]]
    for p in sorted(sources):
        if SKIP_DIRS & set(p.relative_to(ROOT).parts):
            continue
        try:
            tree = ast.parse(p.read_text(encoding="utf-8"))
        except SyntaxError:
            continue    # a shell script
        for node in ast.walk(tree):
            if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
                doc = ast.get_docstring(node, clean=False)
                if doc:
                    yield p, doc


def resolves(name: str, files: list[str]) -> bool:
    bare = re.sub(r"^(\.\./|\./)+", "", name)
    return any(f == bare or f.endswith("/" + bare) for f in files)


def unresolved() -> list[str]:
    files = repository_files()
    bad = []
    for path, text in documents():
        for m in REFERENCE.finditer(text):
            name = m.group(1)
            written = name in OUTPUTS or any(re.fullmatch(pat, name) for pat in OUTPUT_FAMILIES)
            if placeholder(name) or written or name in CITED or resolves(name, files):
                continue
            bad.append(f"{path.relative_to(ROOT)}: {name}")
    return sorted(set(bad))


def test_reference_pattern_and_resolution():
    """The checker itself: it finds references in prose and resolves them the way the docs mean them."""
    files = ["flightwind_ros/graph/scenario.py", "config/vehicles/f450.yaml", "msg_docs/grid.md"]
    missing = "TOPICS" + ".md"   # a name that does not ship (split so that this file names no such file)
    text = f"see msg_docs/grid.md, `graph/scenario.py` and file: ../vehicles/f450.yaml; not {missing} (team)"
    names = [m.group(1) for m in REFERENCE.finditer(text)]
    assert names == ["msg_docs/grid.md", "graph/scenario.py", "../vehicles/f450.yaml", missing]
    assert [resolves(n, files) for n in names] == [True, True, True, False]
    assert placeholder("PLAN.json") and placeholder("OUT/cases/case_NNNNN.json") and not placeholder("rotor.yaml")


def test_every_named_file_exists():
    bad = unresolved()
    assert not bad, "docs/docstrings name files that do not ship (point them at msg_docs/ or docs/, or say " \
                    "the thing in place):\n" + "\n".join(bad)


def test_listed_outputs_are_written_by_the_product():
    """An OUTPUTS entry must be a name the package really writes (so the list cannot hide a dead reference)."""
    source = "\n".join(p.read_text(encoding="utf-8") for p in (ROOT / "flightwind_ros").rglob("*.py"))
    missing = sorted(n for n in [*OUTPUTS, *OUTPUT_FAMILIES.values()] if n not in source)
    assert not missing, missing
