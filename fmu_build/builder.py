"""Build the ``ElasticPlate`` and ``PlateController`` FMUs with pythonfmu.

Usage::

    python build_fmus.py [--out DIR] [--stations NS] [--field-rows NXF] [--force] [--entry shim|pythonfmu]
    python -m fmu_build [--out DIR] [--stations NS] [--field-rows NXF] [--force] [--entry shim|pythonfmu]

(``build_fmus.py`` at the repository root is only this module's command line.)

Each FMU is staged in a temporary folder that holds the slave script, the
``build_config.json`` beside it (read by the slave through
:func:`fmu_common.contract.load_build_config`) and copies of the project
packages ``fmu_common``, ``fmu_plate`` and ``fmu_controller`` without ``__pycache__``
(not ``verification``, ``cosim``, ``plate_studies``, ``fmu_build`` or the benchmarks). Both FMUs
bundle identical copies of the three packages (FMUs that pythonfmu loads into
one process share its interpreter, and so ``sys.modules``). pythonfmu's builder runs in a fresh Python
process whose working directory is the staging folder, so the FMU is built
from, and instantiated with, exactly the files it carries. Before that, the
imports of the slave script and of the bundled packages are checked: nothing
beyond the standard library, numpy, scipy, pythonfmu and the bundled packages
(optional imports guarded by ``try/except ImportError`` excepted).

After the build, ``modelDescription.xml`` is patched where pythonfmu 0.7 leaves
it incomplete (it writes no ``ModelStructure/InitialUnknowns``), and the FMU must
pass :func:`fmpy.validation.validate_fmu` and the FMI 2.0 table of allowed
(causality, variability, initial) combinations (:mod:`fmu_build.fmi_variables`, which
validate_fmu does not check) with no problem, or the build fails.

The entry library is chosen by one build option, ``entry`` (:data:`ENTRIES`). With
``"shim"`` (the default) on Linux, when a C compiler (``gcc`` or ``cc``) and the
building interpreter's ``Python.h`` are found, ``binaries/linux64/<name>.so`` is the
shim ``shim/fmi2_shim.c`` compiled here: it loads the libpython of the building
interpreter (recorded at build time) with ``RTLD_GLOBAL``, then the project's own FMI
implementation ``shim/fmi2_python.c``, compiled beside it as ``<name>.python.so``, and
forwards the FMI calls, with the status channel of :mod:`fmu_common.fmi_guard`
(``docs/fmi_hardening.md``, ``docs/speed.md``). With ``"pythonfmu"``, or without a
compiler or the headers, the build keeps pythonfmu's library as the entry (and says
so on stderr when it was not asked for); a host that is not Python then needs
``LD_PRELOAD``, and refusals are ``fmi2Fatal``.

A build is skipped when ``DIR/<name>.fmu`` was built from the same inputs: the
SHA-256 of the slave script, the bundled package files, the build options, the
pythonfmu version and this module is stored in the FMU as
``resources/build_info.json`` and compared on the next run.
"""
from __future__ import annotations

import argparse
import ast
import contextlib
import hashlib
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping, Sequence
from xml.dom.minidom import parseString
from xml.etree import ElementTree as ET

from . import fmi_variables

__all__ = [
    "BuildError",
    "FmuSpec",
    "FMUS",
    "PACKAGES",
    "build",
    "build_fmu",
    "build_named",
    "ENTRIES",
    "c_compiler",
    "fmus_or_build",
    "foreign_imports",
    "input_hash",
    "patch_model_description",
    "main",
]

#: The repository root (this module is ``fmu_build/builder.py``).
REPO = Path(__file__).resolve().parents[1]
#: Project packages bundled, identical, into every FMU.
PACKAGES: tuple[str, ...] = ("fmu_common", "fmu_plate", "fmu_controller")
#: Default output folder: ``dist/`` of the source tree (or of the working directory
#: when this module is installed without its source tree).
DEFAULT_OUT = REPO / "dist" if (REPO / "pyproject.toml").is_file() else Path("dist")
#: Name of the build record stored in the FMU's resources.
BUILD_INFO = "build_info.json"
#: Top-level modules a slave may import at run time besides the standard library
#: and the bundled packages.
RUNTIME_MODULES: frozenset[str] = frozenset({"numpy", "scipy", "pythonfmu"})
#: FMI capability flags written into ``<CoSimulation>``.
MODEL_OPTIONS: dict[str, bool] = {"canGetAndSetFMUstate": True, "canSerializeFMUstate": True}
#: Source of the FMUs' entry library on Linux (see the module docstring).
SHIM_SOURCE = REPO / "shim" / "fmi2_shim.c"
#: Source of the FMI implementation on the Python C API that the shim loads.
PYTHON_ENTRY_SOURCE = REPO / "shim" / "fmi2_python.c"
#: The FMI 2.0 types both entry sources include.
ENTRY_TYPES = REPO / "shim" / "fmi2_types.h"
#: Values of the ``entry`` build option: the project's library (with pythonfmu's as the
#: fallback where it cannot be built) or pythonfmu's library.
ENTRIES: tuple[str, ...] = ("shim", "pythonfmu")


class BuildError(RuntimeError):
    """An FMU could not be built, or what was built is not a valid FMU."""


@dataclass(frozen=True)
class FmuSpec:
    """One FMU of the project.

    Parameters
    ----------
    name : str
        Model identifier, which is the slave class name and the FMU file stem.
    script : pathlib.Path
        The slave script. Its module name must differ between the FMUs.
    """

    name: str
    script: Path


#: The project's FMUs, in build order.
FMUS: tuple[FmuSpec, ...] = (
    FmuSpec("ElasticPlate", REPO / "fmu_plate" / "elastic_plate_fmu.py"),
    FmuSpec("PlateController", REPO / "fmu_controller" / "plate_controller_fmu.py"),
)


# --------------------------------------------------------------------------- inputs and hashing
def _package_files(package: Path) -> list[Path]:
    """Files of ``package`` that go into an FMU: no caches, no hidden files, sorted."""
    if not package.is_dir():
        raise BuildError(f"package folder {package} does not exist")
    files = []
    for path in sorted(package.rglob("*")):
        rel = path.relative_to(package)
        if any(part == "__pycache__" or part.startswith(".") for part in rel.parts):
            continue
        if path.is_file() and path.suffix not in {".pyc", ".pyo"}:
            files.append(path)
    return files


def _copy_package(package: Path, dest: Path) -> Path:
    """Copy the FMU-relevant files of ``package`` to ``dest/<name>``; return the copy."""
    target = dest / package.name
    for f in _package_files(package):
        out = target / f.relative_to(package)
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(f, out)
    target.mkdir(parents=True, exist_ok=True)
    return target


def input_hash(script: Path, packages: Sequence[Path], options: Mapping[str, object]) -> str:
    """SHA-256 over everything that determines the content of an FMU.

    Parameters
    ----------
    script : pathlib.Path
        The slave script.
    packages : sequence of pathlib.Path
        Package folders bundled with the script.
    options : mapping
        Build options (sizes, capability flags); must be JSON serialisable.

    Returns
    -------
    str
        Hex digest.
    """
    import pythonfmu

    h = hashlib.sha256()

    def feed(label: str, data: bytes) -> None:
        h.update(label.encode() + b"\0" + len(data).to_bytes(8, "little") + data)

    feed("options", json.dumps(dict(options), sort_keys=True).encode())
    feed("pythonfmu", pythonfmu.__version__.encode())
    feed("fmu_build/builder.py", Path(__file__).read_bytes())
    feed("fmu_build/fmi_variables.py", Path(fmi_variables.__file__).read_bytes())  # the build's checks
    feed("script:" + script.name, script.read_bytes())
    for package in packages:
        for f in _package_files(package):
            feed(f"{package.name}/{f.relative_to(package).as_posix()}", f.read_bytes())
    return h.hexdigest()


def _stored_hash(fmu: Path) -> str | None:
    """The input hash recorded in an existing FMU, or None."""
    try:
        with zipfile.ZipFile(fmu) as zf:
            info = json.loads(zf.read(f"resources/{BUILD_INFO}"))
        return str(info["input_hash"])
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None


# --------------------------------------------------------------------------- the builder process
# Runs in a fresh interpreter whose working directory is the staging folder, so
# that the staged (bundled) packages are the ones imported.
_BUILDER = r"""
import json, sys
args = json.loads(sys.argv[1])
sys.path.insert(0, args["stage"])
from pathlib import Path
from pythonfmu.builder import FmuBuilder, get_model_class
script = Path(args["script"])
cls = get_model_class(script)  # imports the slave module
if args["name"] and cls.__name__ != args["name"]:
    sys.exit("BUILD-ERROR: %s defines slave class %s, expected %s"
             % (script.name, cls.__name__, args["name"]))
FmuBuilder.build_FMU(script, dest=args["dest"], project_files=args["project_files"],
                     **args["options"])  # instantiates the slave class
"""


_OPTIONAL_IMPORT_ERRORS = {"ImportError", "ModuleNotFoundError", "Exception", "BaseException"}


def foreign_imports(files: Iterable[Path], allowed: Iterable[str]) -> list[str]:
    """Imports in ``files`` of modules that an FMU cannot rely on at run time.

    Allowed are the standard library, the ``allowed`` top-level names and relative
    imports; an import inside ``try:`` whose handler catches ``ImportError`` (or a
    base class) counts as optional and is allowed too.

    Parameters
    ----------
    files : iterable of pathlib.Path
        Python sources (other files are skipped).
    allowed : iterable of str
        Allowed top-level module names besides the standard library.

    Returns
    -------
    list of str
        ``"file:line: module"`` for each offending import.
    """
    ok = set(sys.stdlib_module_names) | set(allowed)
    found = []
    for path in files:
        if path.suffix != ".py":
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        guarded: set[int] = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.Try):
                names = set()
                for handler in node.handlers:
                    t = handler.type
                    if t is None:
                        names.add("BaseException")
                    for e in (t.elts if isinstance(t, ast.Tuple) else [t] if t is not None else []):
                        if isinstance(e, ast.Name):
                            names.add(e.id)
                if names & _OPTIONAL_IMPORT_ERRORS:
                    guarded.update(id(n) for stmt in node.body for n in ast.walk(stmt))
        for node in ast.walk(tree):
            if id(node) in guarded:
                continue
            if isinstance(node, ast.Import):
                modules = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                modules = [node.module]
            else:
                continue
            for m in modules:
                if m.split(".")[0] not in ok:
                    found.append(f"{path.name}:{node.lineno}: {m}")
    return found


def _run_builder(stage: Path, script: Path, name: str | None, dest: Path,
                 project_files: list[Path]) -> None:
    args = {
        "stage": str(stage),
        "script": str(script),
        "name": name,
        "dest": str(dest),
        "project_files": [str(p) for p in project_files],
        "options": MODEL_OPTIONS,
    }
    # the staging folder comes first on sys.path, before PYTHONPATH and an editable install
    proc = subprocess.run(
        [sys.executable, "-c", _BUILDER, json.dumps(args)],
        cwd=stage, capture_output=True, text=True, stdin=subprocess.DEVNULL,
    )
    if proc.returncode != 0:
        err = proc.stderr.strip()
        lines = [ln for ln in err.splitlines() if ln.startswith("BUILD-ERROR: ")]
        reason = lines[-1][len("BUILD-ERROR: "):] if lines else err[-4000:]
        raise BuildError(f"pythonfmu could not build {name or script.stem} from {script.name}: {reason}")


# --------------------------------------------------------------------------- modelDescription patch
def patch_model_description(xml: bytes) -> bytes:
    """Complete a modelDescription.xml written by pythonfmu 0.7.

    pythonfmu writes ``ModelStructure/Outputs`` but no ``InitialUnknowns``; FMI 2.0
    (section 2.2.8) requires one ``Unknown`` for every output with
    ``initial="approx"`` or ``"calculated"`` and every calculated parameter. The
    ``Unknown`` elements carry no ``dependencies`` attribute, which FMI 2.0 reads as
    "depends on all knowns", the safe statement for a Python slave.

    Parameters
    ----------
    xml : bytes
        The model description.

    Returns
    -------
    bytes
        The patched model description (unchanged content when nothing is missing).
    """
    root = ET.fromstring(xml)
    variables = root.find("ModelVariables")
    structure = root.find("ModelStructure")
    if variables is None or structure is None:
        raise BuildError("modelDescription.xml has no ModelVariables or ModelStructure")
    expected: list[int] = []
    for index, sv in enumerate(variables.findall("ScalarVariable"), start=1):
        causality = sv.get("causality", "local")
        initial = sv.get("initial")
        if causality == "output" and initial in {"approx", "calculated"}:
            expected.append(index)
        elif causality == "calculatedParameter":
            expected.append(index)
    existing = structure.find("InitialUnknowns")
    if existing is not None:
        structure.remove(existing)
    if expected:
        node = ET.Element("InitialUnknowns")
        for index in expected:
            ET.SubElement(node, "Unknown", index=str(index))
        # order required by the schema: Outputs, Derivatives, InitialUnknowns
        structure.append(node)
    for element in root.iter():  # drop pythonfmu's pretty-print whitespace before re-indenting
        if element.text is not None and not element.text.strip():
            element.text = None
        if element.tail is not None and not element.tail.strip():
            element.tail = None
    return parseString(ET.tostring(root, encoding="UTF-8")).toprettyxml(
        indent="  ", encoding="UTF-8")


# --------------------------------------------------------------------------- the entry library (shim)
def c_compiler() -> str | None:
    """Path of a C compiler for the shim (``$CC``, ``gcc`` or ``cc``) on Linux, else None."""
    if not sys.platform.startswith("linux"):
        return None
    for name in (os.environ.get("CC"), "gcc", "cc"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def libpython_paths() -> tuple[str, str]:
    """The building interpreter's shared libpython: ``(path, soname)``; empty strings if it has none."""
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    soname = sysconfig.get_config_var("INSTSONAME") or ""
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        return "", ""  # a static interpreter: the shim still gives the status channel to Python hosts
    for name in (soname, sysconfig.get_config_var("LDLIBRARY") or ""):
        if name and os.path.isfile(os.path.join(libdir, name)):
            return os.path.join(libdir, name), soname
    return "", soname


def python_headers() -> str | None:
    """The building interpreter's include folder when it has ``Python.h``, else None."""
    include = sysconfig.get_config_var("INCLUDEPY") or ""
    return include if os.path.isfile(os.path.join(include, "Python.h")) else None


def _compile(compiler: str, source: Path, out: Path, flags: list[str]) -> None:
    cmd = [compiler, "-std=c99", "-O2", "-shared", "-fPIC", "-fvisibility=hidden", "-Wall", "-Wextra",
           *flags, "-o", str(out), str(source), "-ldl", "-lpthread"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"compiling the FMU entry library {source.name} failed:\n{proc.stderr[-3000:]}")


def compile_shim(identifier: str, dest: Path, compiler: str) -> tuple[Path, Path]:
    """Compile the entry library of the FMU ``identifier`` into ``dest``.

    Returns
    -------
    shim, inner : pathlib.Path
        ``dest/<identifier>.so`` (:data:`SHIM_SOURCE`) and ``dest/<identifier>.python.so``
        (:data:`PYTHON_ENTRY_SOURCE`, against the building interpreter's headers).

    Raises
    ------
    BuildError
        When the compiler fails.
    """
    path, soname = libpython_paths()
    shim, inner = dest / f"{identifier}.so", dest / f"{identifier}.python.so"
    _compile(compiler, SHIM_SOURCE, shim, [f'-DSHIM_INNER="{inner.name}"', f'-DSHIM_LIBPYTHON="{path}"',
                                           f'-DSHIM_LIBPYTHON_SONAME="{soname}"'])
    _compile(compiler, PYTHON_ENTRY_SOURCE, inner, [f"-I{python_headers()}", f'-DENTRY_MODEL="{identifier}"'])
    return shim, inner


def _choose_entry(options: dict, entry: str) -> str | None:
    """Record in ``options`` which entry library the FMU gets; return the C compiler, or None.

    The choice enters the input hash: a build with a compiler differs from one without.
    """
    if entry not in ENTRIES:
        raise BuildError(f"entry = {entry!r}: the entry library is one of {', '.join(ENTRIES)}")
    # False in an install without the source tree
    sources = SHIM_SOURCE.is_file() and PYTHON_ENTRY_SOURCE.is_file() and ENTRY_TYPES.is_file()
    compiler = c_compiler() if entry == "shim" and sources and python_headers() else None
    options["entry"] = {"linux64": "shim" if compiler else "pythonfmu", "win64": "pythonfmu"}
    if compiler:
        options["shim_sha256"] = hashlib.sha256(SHIM_SOURCE.read_bytes() + PYTHON_ENTRY_SOURCE.read_bytes()
                                                  + ENTRY_TYPES.read_bytes()).hexdigest()
        options["libpython"] = libpython_paths()[0]
    return compiler


def _finish(raw_fmu: Path, target: Path, info: dict, shim: tuple[Path, Path] | None = None) -> None:
    """Copy ``raw_fmu`` to ``target`` with the patched model description, build info and entry library
    (``shim``: the two libraries of :func:`compile_shim`, which replace pythonfmu's)."""
    tmp = target.with_name(f".{target.name}.part")
    entry_so = f"binaries/linux64/{info['model_identifier']}.so"
    with zipfile.ZipFile(raw_fmu) as src, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = patch_model_description(data)
            elif item.filename == f"resources/{BUILD_INFO}":
                continue
            elif item.filename == entry_so and shim is not None:
                dst.writestr(entry_so.replace(".so", ".python.so"), shim[1].read_bytes())
                data = shim[0].read_bytes()
            dst.writestr(item.filename, data)
        dst.writestr(f"resources/{BUILD_INFO}", json.dumps(info, indent=1, sort_keys=True))
    from fmpy.validation import validate_fmu

    with zipfile.ZipFile(tmp) as fmu:  # the FMI 2.0 table that validate_fmu does not check
        problems = fmi_variables.variable_problems(fmu.read("modelDescription.xml"))
    problems = problems or validate_fmu(str(tmp))
    if problems:
        tmp.unlink()
        raise BuildError(f"{target.name} does not validate:\n  " + "\n  ".join(problems))
    os.replace(tmp, target)


# --------------------------------------------------------------------------- public API
def build_fmu(
    script: str | Path,
    out_dir: str | Path,
    *,
    name: str | None = None,
    stations: int = 37,
    field_rows: int = 5,
    packages: Sequence[str | Path] = PACKAGES,
    force: bool = False,
    quiet: bool = False,
    entry: str = "shim",
) -> tuple[Path, bool]:
    """Build one FMU from a pythonfmu slave script, unless it is up to date.

    Parameters
    ----------
    script : str or pathlib.Path
        The slave script; its module name becomes a top-level module in the FMU.
    out_dir : str or pathlib.Path
        Folder of the FMU, created if needed.
    name : str, optional
        Model identifier (the slave class name); default: the script's class.
        The FMU is written to ``out_dir/<name>.fmu``.
    stations, field_rows : int
        Sizes written to ``build_config.json`` beside the slave script.
    packages : sequence of str or pathlib.Path
        Package folders to bundle (relative names are taken in the repository).
    force : bool
        Rebuild even when the FMU is up to date.
    quiet : bool
        Print nothing.
    entry : str
        The entry library, one of :data:`ENTRIES` (see the module docstring).

    Returns
    -------
    path : pathlib.Path
        The FMU.
    built : bool
        False when the existing FMU was up to date and the build was skipped.

    Raises
    ------
    BuildError
        When pythonfmu fails, the slave imports a module that is not available at
        run time, or the result does not pass ``fmpy.validation.validate_fmu``.
    """
    from fmu_common.contract import BuildConfig

    script = Path(script).resolve()
    if not script.is_file():
        raise BuildError(f"slave script {script} does not exist")
    config = BuildConfig(stations=stations, field_rows=field_rows)
    pkg_paths = [Path(p) if Path(p).is_absolute() else REPO / p for p in packages]
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    options = {"stations": config.stations, "field_rows": config.field_rows, **MODEL_OPTIONS}
    bundled = [script] + [f for pkg in pkg_paths for f in _package_files(pkg)]
    foreign = foreign_imports(bundled, RUNTIME_MODULES | {p.name for p in pkg_paths} | {script.stem})
    if foreign:
        raise BuildError(f"{script.name} and the bundled packages import modules that the FMU cannot "
                         f"rely on (allowed at run time: the standard library, "
                         f"{', '.join(sorted(RUNTIME_MODULES))} and the bundled packages; guard an "
                         f"optional import with try/except ImportError):\n  " + "\n  ".join(foreign))
    compiler = _choose_entry(options, entry)
    digest = input_hash(script, pkg_paths, options)
    if name is not None:
        target = out_dir / f"{name}.fmu"
        if not force and target.is_file() and _stored_hash(target) == digest:
            if not quiet:
                print(f"up to date: {target} (inputs unchanged)")
            return target, False

    with tempfile.TemporaryDirectory(prefix="build_fmus_") as tmp:
        stage = Path(tmp) / "stage"
        stage.mkdir()
        staged_script = stage / script.name
        shutil.copy2(script, staged_script)
        project_files = [config.write(stage)]
        project_files += [_copy_package(pkg, stage) for pkg in pkg_paths]
        raw = Path(tmp) / "raw"
        raw.mkdir()
        _run_builder(stage, staged_script, name, raw, project_files)
        built = sorted(raw.glob("*.fmu"))
        if len(built) != 1:
            raise BuildError(f"pythonfmu produced {len(built)} FMUs from {script.name}")
        identifier = built[0].stem
        target = out_dir / f"{identifier}.fmu"
        if name is None and not force and target.is_file() and _stored_hash(target) == digest:
            if not quiet:
                print(f"up to date: {target} (inputs unchanged)")
            return target, False
        info = {
            "input_hash": digest,
            "model_identifier": identifier,
            "script": script.name,
            "packages": [p.name for p in pkg_paths],
            **options,
        }
        shim = compile_shim(identifier, Path(tmp), compiler) if compiler else None
        _finish(built[0], target, info, shim)
    _report_built(target, config, compiler, quiet, entry)
    return target, True


def _report_built(target: Path, config: Any, compiler: str | None, quiet: bool, entry: str) -> None:
    if not compiler and entry == "shim":  # said even when quiet: the FMU is not what a host without Python can load
        print(f"NOTE: no C compiler found (or no Python.h): {target.name} keeps pythonfmu's binary as its entry library; a host "
              "that is not Python needs libpython in LD_PRELOAD, and refusals are fmi2Fatal "
              "(docs/fmi_hardening.md)", file=sys.stderr)
    if not quiet:
        print(f"built: {target} (stations={config.stations}, field_rows={config.field_rows}, "
              f"entry: {'shim' if compiler else 'pythonfmu'})")


def build(
    out_dir: str | Path = DEFAULT_OUT,
    stations: int = 37,
    field_rows: int = 5,
    force: bool = False,
    *,
    quiet: bool = False,
    entry: str = "shim",
) -> dict[str, Path]:
    """Build the project's FMUs (``ElasticPlate``, ``PlateController``) into ``out_dir``.

    Parameters
    ----------
    out_dir : str or pathlib.Path
        Destination folder, default :data:`DEFAULT_OUT` (``dist/`` of the repository).
    stations : int
        ``Ns``, stations along the edges (both FMUs use the same grid).
    field_rows : int
        ``Nxf``, x positions of the field outputs.
    force : bool
        Rebuild even what is up to date.
    quiet : bool
        Print nothing.
    entry : str
        The entry library, one of :data:`ENTRIES`.

    Returns
    -------
    dict of str to pathlib.Path
        Model identifier to FMU path, for every FMU whose slave script exists.
        A missing slave script is reported on stderr and its FMU left out.

    Notes
    -----
    All FMUs are built from one snapshot of the packages, taken at the start, so
    they bundle identical copies even while the sources are being edited.
    """
    result: dict[str, Path] = {}
    # one snapshot of the sources for all FMUs, so that they bundle identical packages
    # even while the tree is being edited
    with tempfile.TemporaryDirectory(prefix="build_fmus_src_") as tmp:
        snapshot = Path(tmp)
        packages = [_copy_package(REPO / name, snapshot) for name in PACKAGES]
        for spec in FMUS:
            if not spec.script.is_file():
                print(f"NOT BUILT: {spec.name}: its slave script "
                      f"{spec.script.relative_to(REPO)} does not exist", file=sys.stderr)
                continue
            try:
                script = snapshot / spec.script.relative_to(REPO)
            except ValueError:  # a script outside the packages
                script = spec.script
            if not script.is_file():
                raise BuildError(f"{spec.script} appeared while building; run again")
            path, _ = build_fmu(script, out_dir, name=spec.name, stations=stations,
                                field_rows=field_rows, packages=packages, force=force, quiet=quiet,
                                entry=entry)
            result[spec.name] = path
    return result


def build_named(name: str, out_dir: str | Path, stations: int = 37, field_rows: int = 5, *,
                force: bool = True, quiet: bool = True) -> Path:
    """Build one of the project's FMUs (:data:`FMUS`) from the working tree into ``out_dir``.

    Unlike :func:`build`, no snapshot is taken and, by default, the FMU is rebuilt
    even when up to date (a test or a benchmark that builds at other sizes).

    Parameters
    ----------
    name : str
        ``"ElasticPlate"`` or ``"PlateController"``.
    out_dir : str or pathlib.Path
        Destination folder (created).
    stations, field_rows : int
        ``Ns`` and ``Nxf`` written to ``build_config.json`` beside the slave.
    force, quiet : bool
        As for :func:`build_fmu`.

    Returns
    -------
    pathlib.Path
        ``out_dir/<name>.fmu``.
    """
    specs = {spec.name: spec for spec in FMUS}
    if name not in specs:
        raise BuildError(f"no FMU named {name!r}; the project's FMUs are {sorted(specs)}")
    path, _ = build_fmu(specs[name].script, out_dir, name=name, stations=stations, field_rows=field_rows,
                        force=force, quiet=quiet)
    return path


@contextlib.contextmanager
def fmus_or_build(fmu_dir: str | Path | None, prefix: str = "fmus_", entry: str = "shim"
                  ) -> Iterator[dict[str, Path]]:
    """The project's FMUs: those in ``fmu_dir``, or built into a temporary folder removed afterwards.

    The ``--fmu-dir`` option of the benchmarks::

        with fmus_or_build(args.fmu_dir, prefix="fuzz_fmus_") as fmus:
            run(fmus["ElasticPlate"], fmus["PlateController"])

    Parameters
    ----------
    fmu_dir : str or pathlib.Path, optional
        A folder holding ``<name>.fmu`` for every FMU of :data:`FMUS` (not checked
        here); None: build them quietly from the working tree.
    prefix : str
        Name prefix of the temporary folder.
    entry : str
        The entry library of the FMUs built (one of :data:`ENTRIES`).

    Yields
    ------
    dict of str to pathlib.Path
        Model identifier to FMU path.
    """
    if fmu_dir is not None:
        yield {spec.name: Path(fmu_dir) / f"{spec.name}.fmu" for spec in FMUS}
        return
    tmp = Path(tempfile.mkdtemp(prefix=prefix))
    try:
        yield build(tmp, quiet=True, entry=entry)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def main(argv: Sequence[str] | None = None, prog: str | None = None) -> int:
    """Command line entry point; returns the exit status (1 if an FMU was not built)."""
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default=str(DEFAULT_OUT), help="output folder (default dist/)")
    parser.add_argument("--stations", type=int, default=37, help="stations Ns along y (default 37)")
    parser.add_argument("--field-rows", type=int, default=5,
                        help="x positions Nxf of the field outputs (default 5)")
    parser.add_argument("--force", action="store_true", help="rebuild even if up to date")
    parser.add_argument("--entry", choices=ENTRIES, default="shim",
                        help="entry library: the project's (default; pythonfmu's where it cannot be built) "
                             "or pythonfmu's")
    args = parser.parse_args(argv)
    try:
        built = build(args.out, stations=args.stations, field_rows=args.field_rows, force=args.force,
                      entry=args.entry)
    except (BuildError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    missing = [spec.name for spec in FMUS if spec.name not in built]
    return 1 if missing else 0


if __name__ == "__main__":
    sys.exit(main())
