"""The package manifests declare what the code needs at run time, nothing more, nothing less.

``rosdep install --from-paths src`` installs what ``src/*/package.xml`` declares, so a module
that a package imports but its manifest omits works in this venv (requirements.txt) and fails
on a ROS install. Each test here parses the sources (``ast``: module-level and function-level
imports alike) and the interface files, and compares them with the manifests:

* every third-party, ROS or workspace module a package imports is declared as
  ``<exec_depend>`` or ``<depend>``, by its rosdep key from :data:`DEPENDENCY_OF_MODULE`;
  a module with no rosdep key is named in one ``<!-- pip: ... -->`` comment instead;
* nothing is declared that nothing imports, except :data:`DECLARED_WITHOUT_IMPORT`;
* imports inside ``try:`` blocks that catch ``ImportError`` are optional and need nothing;
* the training stack (torch, stable-baselines3, gymnasium, tensorboard) stays out of every
  manifest: only :data:`TRAINING_ONLY_CTR_CORE_MODULES` may import it.

Imports by name (``importlib.import_module``) are invisible to ``ast``; what they need is
justified in :data:`DECLARED_WITHOUT_IMPORT`.
"""

from __future__ import annotations

import ast
import re
import sys
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
REQUIREMENTS = ROOT / "requirements.txt"

# Top-level module -> rosdep key, or "pip:NAME" where rosdep has no key (NAME as pinned in
# requirements.txt). Keys checked in ros/rosdistro: rosdep/python.yaml for python3-*,
# jazzy/distribution.yaml for the ROS packages.
DEPENDENCY_OF_MODULE = {
    # ROS 2 packages: the rosdep key is the package name.
    "action_msgs": "action_msgs",
    "ament_index_python": "ament_index_python",
    "builtin_interfaces": "builtin_interfaces",
    "diagnostic_msgs": "diagnostic_msgs",
    "geometry_msgs": "geometry_msgs",
    "launch": "launch",
    "launch_ros": "launch_ros",
    "nav_msgs": "nav_msgs",
    "rcl_interfaces": "rcl_interfaces",
    "rclpy": "rclpy",
    "rosgraph_msgs": "rosgraph_msgs",
    "sensor_msgs": "sensor_msgs",
    "std_msgs": "std_msgs",
    "visualization_msgs": "visualization_msgs",
    # Python libraries.
    "matplotlib": "python3-matplotlib",
    "numba": "python3-numba",
    "numpy": "python3-numpy",
    "rosbags": "python3-rosbags-pip",
    "scipy": "python3-scipy",
    "yaml": "python3-yaml",
    "safetensors": "pip:safetensors",  # no python3-safetensors key in rosdep
    # Training only: listed so that a manifest that declares them is caught.
    "gymnasium": "python3-gymnasium-pip",
    "stable_baselines3": "python3-stable-baselines3-pip",
    "tensorboard": "python3-tensorboard-pip",
    "torch": "python3-torch",
}

# The training stack: module -> pip name in requirements.txt. Run-time code must not need it.
TRAINING_ONLY_DEPENDENCIES = {
    "gymnasium": "gymnasium",
    "stable_baselines3": "stable-baselines3",
    "tensorboard": "tensorboard",
    "torch": "torch",
}

# The ctr_core modules that import the training stack, directly or through another of these
# at module level: the gymnasium environment, its goal-sampling wrappers, its roll-outs, the
# DDPG training and its written-out update. Their imports are kept out of ctr_core's
# manifest, so only training/ and the tests may use them.
TRAINING_ONLY_CTR_CORE_MODULES = frozenset({
    "ctr_core.env",
    "ctr_core.evaluation",
    "ctr_core.goal_sampling",
    "ctr_core.learning",
    "ctr_core.mlp_update",
})

# (package, declared key) -> why it is declared although no Python file imports it.
DECLARED_WITHOUT_IMPORT = {
    ("ctr_interfaces", "rosidl_default_runtime"):
        "the generated message code loads the rosidl type support at run time",
    ("ctr_bringup", "ctr_interfaces"):
        "record.py imports the recorded message classes by name (importlib)",
    ("ctr_bringup", "ctr_sim_node"): "launched as an executable, not imported",
    ("ctr_bringup", "ctr_policy_node"): "launched as an executable, not imported",
    ("ctr_bringup", "ctr_trajectory_node"): "launched as an executable, not imported",
    ("ctr_bringup", "rviz2"): "launched as an executable (rviz:=true), not imported",
}

PIP_COMMENT = re.compile(
    r"pip: (?P<names>[A-Za-z0-9][\w.-]*(?: [A-Za-z0-9][\w.-]*)*)"
    r" \(no rosdep key; requirements\.txt at the repository root pins them\)")
PIP_COMMENT_FORM = ("<!-- pip: NAME NAME ... (no rosdep key; requirements.txt at the "
                    "repository root pins them) -->")
OPTIONAL_IMPORT_ERRORS = {"ImportError", "ModuleNotFoundError"}
INTERFACE_FOLDERS = ("msg", "srv", "action")


@dataclass(frozen=True)
class ImportSite:
    """One imported module: dotted name, where, and whether it runs at import time."""

    module: str
    file: Path
    line: int
    module_level: bool

    @property
    def top_level(self) -> str:
        return self.module.split(".")[0]

    def where(self) -> str:
        return f"{self.file.relative_to(ROOT)}:{self.line}"


@dataclass(frozen=True)
class Manifest:
    """What a package.xml declares for run time."""

    name: str
    build_type: str
    depends: frozenset[str]  # <depend>
    exec_depends: frozenset[str]  # <exec_depend>
    comments: tuple[str, ...]

    @property
    def runtime(self) -> frozenset[str]:
        return self.depends | self.exec_depends


def read_manifest(folder: Path) -> Manifest:
    """Parse package.xml, keeping its comments (the pip and training notes live there)."""
    parser = ElementTree.XMLParser(target=ElementTree.TreeBuilder(insert_comments=True))
    root = ElementTree.parse(folder / "package.xml", parser).getroot()

    def texts(tag: str) -> frozenset[str]:
        return frozenset(element.text.strip() for element in root.findall(tag))

    comments = tuple(element.text.strip() for element in root.iter()
                     if element.tag is ElementTree.Comment)
    return Manifest(name=root.findtext("name").strip(),
                    build_type=root.findtext("export/build_type").strip(),
                    depends=texts("depend"), exec_depends=texts("exec_depend"),
                    comments=comments)


def pip_names(manifest: Manifest) -> set[str]:
    """Names in the manifest's one ``<!-- pip: ... -->`` comment (empty without one)."""
    notes = [text for text in manifest.comments if text.lower().startswith("pip")]
    assert len(notes) <= 1, f"{manifest.name}: more than one pip comment: {notes}"
    if not notes:
        return set()
    match = PIP_COMMENT.fullmatch(notes[0])
    assert match, (f"{manifest.name}: pip comment {notes[0]!r} is not of the form "
                   f"{PIP_COMMENT_FORM}")
    return set(match["names"].split())


PACKAGE_FOLDERS = sorted(path.parent for path in SRC.glob("*/package.xml"))
MANIFESTS = {manifest.name: manifest for manifest in map(read_manifest, PACKAGE_FOLDERS)}
WORKSPACE_PACKAGES = frozenset(MANIFESTS)
PYTHON_PACKAGES = sorted(name for name, manifest in MANIFESTS.items()
                         if manifest.build_type == "ament_python")
INTERFACE_PACKAGES = sorted(name for name, manifest in MANIFESTS.items()
                            if manifest.build_type == "ament_cmake")


def _catches_import_error(handler: ast.ExceptHandler) -> bool:
    if handler.type is None:
        return False  # a bare except: hides other errors too; declare the module instead
    caught = handler.type.elts if isinstance(handler.type, ast.Tuple) else [handler.type]
    return any(isinstance(name, ast.Name) and name.id in OPTIONAL_IMPORT_ERRORS
               for name in caught)


def _is_type_checking(test: ast.expr) -> bool:
    return ((isinstance(test, ast.Name) and test.id == "TYPE_CHECKING")
            or (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"))


class _ImportCollector(ast.NodeVisitor):
    """Collects the imports a module needs: all but optional and ``TYPE_CHECKING`` ones."""

    def __init__(self, file: Path) -> None:
        self.file = file
        self.sites: list[ImportSite] = []
        self._function_depth = 0

    def _add(self, module: str, node: ast.stmt) -> None:
        self.sites.append(ImportSite(module, self.file, node.lineno, self._function_depth == 0))

    def visit_Import(self, node: ast.Import) -> None:
        for alias in node.names:
            self._add(alias.name, node)

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        if node.level:
            return  # relative: the package's own module
        self._add(node.module, node)
        for alias in node.names:  # `from pkg import submodule` imports pkg.submodule too
            self._add(f"{node.module}.{alias.name}", node)

    def _visit_function(self, node: ast.AST) -> None:
        self._function_depth += 1
        self.generic_visit(node)
        self._function_depth -= 1

    visit_FunctionDef = visit_AsyncFunctionDef = visit_Lambda = _visit_function

    def visit_Try(self, node: ast.Try) -> None:
        if not any(_catches_import_error(handler) for handler in node.handlers):
            self.body_visit(node.body)
        for part in (node.handlers, node.orelse, node.finalbody):
            self.body_visit(part)

    visit_TryStar = visit_Try

    def visit_If(self, node: ast.If) -> None:
        if not _is_type_checking(node.test):  # never runs: annotations only
            self.body_visit(node.body)
        self.body_visit(node.orelse)
        self.visit(node.test)

    def body_visit(self, statements: list[ast.AST]) -> None:
        for statement in statements:
            self.visit(statement)


def imports_of(file: Path) -> list[ImportSite]:
    """The modules a Python file needs (see :class:`_ImportCollector`)."""
    collector = _ImportCollector(file)
    collector.visit(ast.parse(file.read_text(encoding="utf-8"), filename=str(file)))
    return collector.sites


def python_files(package: str) -> list[Path]:
    """The package's Python sources, launch files included. setup.py is left out: colcon
    runs it at build time with its own setuptools; nothing installed imports it."""
    folder = SRC / package
    return sorted(path for path in folder.rglob("*.py")
                  if path != folder / "setup.py" and "__pycache__" not in path.parts)


def module_name(file: Path) -> str:
    """Dotted name of a module of ctr_core: src/ctr_core/ctr_core/a/b.py -> ctr_core.a.b."""
    parts = list(file.relative_to(SRC / "ctr_core").with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


CTR_CORE_MODULES = {module_name(file): file for file in python_files("ctr_core")
                    if (SRC / "ctr_core" / "ctr_core") in file.parents}


def _training_only_ctr_core_modules() -> dict[str, str]:
    """ctr_core modules that need the training stack -> why. A module needs it where it
    imports it anywhere, or imports at module level a ctr_core module that needs it (the
    parent packages included: importing ctr_core.robot runs ctr_core/__init__.py)."""
    direct, loads = {}, {}
    for name, file in CTR_CORE_MODULES.items():
        loaded = {".".join(name.split(".")[:depth]) for depth in range(1, name.count(".") + 1)}
        for site in imports_of(file):
            if site.top_level in TRAINING_ONLY_DEPENDENCIES:
                direct.setdefault(name, f"imports {site.top_level} at {site.where()}")
            elif site.module_level and site.module in CTR_CORE_MODULES:
                loaded.add(site.module)
        loads[name] = loaded - {name}
    reasons = dict(direct)
    changed = True
    while changed:  # the transitive closure over module-level imports
        changed = False
        for name, loaded in loads.items():
            through = sorted(loaded & reasons.keys())
            if name not in reasons and through:
                reasons[name] = f"loads {through[0]}, which {reasons[through[0]]}"
                changed = True
    return reasons


TRAINING_ONLY_REASONS = _training_only_ctr_core_modules()


def runtime_imports(package: str) -> list[ImportSite]:
    """Third-party, ROS and workspace imports of a package's run-time code (outside the
    standard library and the package itself; ctr_core's training-only modules left out)."""
    sites = []
    for file in python_files(package):
        if package == "ctr_core" and module_name(file) in TRAINING_ONLY_CTR_CORE_MODULES:
            continue
        sites += [site for site in imports_of(file)
                  if site.top_level not in sys.stdlib_module_names
                  and site.top_level != package]
    return sites


def unknown_module_message(package: str, site: ImportSite) -> str:
    return (f"{package}: {site.where()} imports '{site.top_level}', which is neither in the "
            f"standard library, a package under src/ nor in DEPENDENCY_OF_MODULE of "
            f"tests/test_manifests.py: add it to that table (its rosdep key from ros/rosdistro "
            f"rosdep/*.yaml, or 'pip:NAME' where there is none) and declare it in "
            f"src/{package}/package.xml")


def needed_dependencies(package: str) -> dict[str, list[ImportSite]]:
    """Keys ("pip:NAME" for pip-only) the package's run-time code needs -> import sites."""
    needed: dict[str, list[ImportSite]] = {}
    for site in runtime_imports(package):
        if site.top_level in TRAINING_ONLY_DEPENDENCIES:
            continue  # never to be declared: the training tests below report it
        if site.top_level in WORKSPACE_PACKAGES:
            key = site.top_level
        else:
            assert site.top_level in DEPENDENCY_OF_MODULE, unknown_module_message(package, site)
            key = DEPENDENCY_OF_MODULE[site.top_level]
        needed.setdefault(key, []).append(site)
    return needed


def interface_type_packages(package: str) -> dict[str, Path]:
    """Packages whose types the .msg/.srv/.action files use (``pkg/Type`` fields) -> a file
    that uses one; action_msgs too where there are actions (their goal and status services)."""
    used = {}
    for folder in INTERFACE_FOLDERS:
        for file in sorted((SRC / package / folder).glob(f"*.{folder}")):
            if folder == "action":
                used.setdefault("action_msgs", file)
            for line in file.read_text(encoding="utf-8").splitlines():
                field = line.split("#", 1)[0].split()
                if field and field[0] != "---" and "/" in field[0]:
                    used.setdefault(field[0].split("/", 1)[0], file)
    used.pop(package, None)
    return used


def pinned_requirements() -> set[str]:
    """Normalized names of the ``name==version`` pins in requirements.txt."""
    names = set()
    for line in REQUIREMENTS.read_text(encoding="utf-8").splitlines():
        requirement = line.split("#", 1)[0].strip()
        if "==" in requirement:
            names.add(normalized(requirement.split("==", 1)[0]))
    return names


def normalized(pip_name: str) -> str:
    return re.sub(r"[-_.]+", "-", pip_name).lower()


def test_packages_found() -> None:
    """The tests below are parametrized by these; an empty list would pass silently."""
    assert PYTHON_PACKAGES and INTERFACE_PACKAGES, sorted(MANIFESTS)
    unknown = {name: manifest.build_type for name, manifest in MANIFESTS.items()
               if name not in PYTHON_PACKAGES + INTERFACE_PACKAGES}
    assert not unknown, f"build types this test does not check yet: {unknown}"


@pytest.mark.parametrize("package", sorted(MANIFESTS))
def test_manifest_parses_as_format_3(package: str) -> None:
    """catkin_pkg (colcon's and rosdep's parser) must accept the manifest."""
    from catkin_pkg.package import parse_package

    parsed = parse_package(str(SRC / package))
    assert parsed.name == package and parsed.package_format == 3


@pytest.mark.parametrize("package", PYTHON_PACKAGES)
def test_imports_are_declared(package: str) -> None:
    """Every imported module's key is an exec_depend (or depend), or, without a rosdep key,
    named in the pip comment; otherwise rosdep leaves it out of a ROS install."""
    manifest = MANIFESTS[package]
    declared_pip = pip_names(manifest)
    missing = []
    for key, sites in sorted(needed_dependencies(package).items()):
        if key.startswith("pip:"):
            if key[len("pip:"):] not in declared_pip:
                missing.append(f"{key[len('pip:'):]} (in its pip comment, {PIP_COMMENT_FORM}):"
                               f" imported at {sites[0].where()}")
        elif key not in manifest.runtime:
            missing.append(f"<exec_depend>{key}</exec_depend>: '{sites[0].top_level}' "
                           f"imported at {sites[0].where()}")
    assert not missing, f"src/{package}/package.xml lacks:\n" + "\n".join(missing)


@pytest.mark.parametrize("package", sorted(MANIFESTS))
def test_declared_dependencies_are_needed(package: str) -> None:
    """A declaration nothing needs installs a package for nothing and hides a stale one;
    the few needed without an import are justified in DECLARED_WITHOUT_IMPORT."""
    manifest = MANIFESTS[package]
    if package in PYTHON_PACKAGES:
        needed = set(needed_dependencies(package))
    else:
        needed = set(interface_type_packages(package))
    extra = sorted(key for key in manifest.runtime
                   if key not in needed and (package, key) not in DECLARED_WITHOUT_IMPORT)
    extra += sorted(f"pip: {name}" for name in pip_names(manifest) - needed_names(needed))
    assert not extra, (f"src/{package}/package.xml declares what none of its files needs: "
                       f"{extra}; remove it, or justify it in DECLARED_WITHOUT_IMPORT")


def needed_names(keys: set[str]) -> set[str]:
    return {key[len("pip:"):] for key in keys if key.startswith("pip:")}


def test_justifications_are_current() -> None:
    """A DECLARED_WITHOUT_IMPORT entry must still be declared and still not be imported."""
    stale = []
    for package, key in DECLARED_WITHOUT_IMPORT:
        if key not in MANIFESTS[package].runtime:
            stale.append(f"{package}: {key} is no longer declared")
        elif package in PYTHON_PACKAGES and key in needed_dependencies(package):
            stale.append(f"{package}: {key} is imported now; the entry is not needed")
    assert not stale, "DECLARED_WITHOUT_IMPORT is out of date:\n" + "\n".join(stale)


@pytest.mark.parametrize("package", sorted(MANIFESTS))
def test_pip_comment_names_are_pinned(package: str) -> None:
    """The pip comment says requirements.txt pins its names: keep that true."""
    unpinned = {name for name in pip_names(MANIFESTS[package])
                if normalized(name) not in pinned_requirements()}
    assert not unpinned, (f"src/{package}/package.xml: pip names {sorted(unpinned)} are not "
                          f"pinned (name==version) in requirements.txt")


@pytest.mark.parametrize("package", INTERFACE_PACKAGES)
def test_interface_dependencies_are_declared(package: str) -> None:
    """rosidl needs each used message package at build time (generators) and at run time
    (the generated code imports it): hence <depend>, not only <exec_depend>."""
    missing = [f"<depend>{used}</depend> (used in {file.relative_to(ROOT)})"
               for used, file in sorted(interface_type_packages(package).items())
               if used not in MANIFESTS[package].depends]
    assert not missing, f"src/{package}/package.xml lacks:\n" + "\n".join(missing)


def test_training_only_modules_are_listed() -> None:
    """TRAINING_ONLY_CTR_CORE_MODULES is exactly the set of ctr_core modules that need the
    training stack; any other that did would make ctr_core need it at run time."""
    found = set(TRAINING_ONLY_REASONS)
    unlisted = [f"{name}: {TRAINING_ONLY_REASONS[name]}"
                for name in sorted(found - TRAINING_ONLY_CTR_CORE_MODULES)]
    assert not unlisted, ("ctr_core modules outside TRAINING_ONLY_CTR_CORE_MODULES need the "
                          "training stack (import it lazily inside try/except ImportError, or "
                          "move the code into a training-only module):\n" + "\n".join(unlisted))
    assert found == TRAINING_ONLY_CTR_CORE_MODULES, (
        f"{sorted(TRAINING_ONLY_CTR_CORE_MODULES - found)} no longer need the training stack: "
        f"remove them from TRAINING_ONLY_CTR_CORE_MODULES so their imports are checked")


@pytest.mark.parametrize("package", sorted(MANIFESTS))
def test_training_stack_is_not_declared(package: str) -> None:
    """The training stack is GBs (torch) that no node needs: rosdep must not install it."""
    manifest = MANIFESTS[package]
    declared = sorted(
        {DEPENDENCY_OF_MODULE[module] for module in TRAINING_ONLY_DEPENDENCIES} & manifest.runtime
        | {normalized(name) for name in pip_names(manifest)}
        & {normalized(name) for name in TRAINING_ONLY_DEPENDENCIES.values()})
    assert not declared, (f"src/{package}/package.xml declares training-only {declared}: "
                          f"they come from requirements.txt")


@pytest.mark.parametrize("package", PYTHON_PACKAGES)
def test_runtime_code_does_not_need_the_training_stack(package: str) -> None:
    """Run-time code that imports the training stack, directly or through a training-only
    ctr_core module, would fail on a ROS install, which rosdep fills from the manifests."""
    offending = {}  # message -> None: one line per import statement, in file order
    for site in runtime_imports(package):
        if site.top_level in TRAINING_ONLY_DEPENDENCIES and package != "ctr_core":
            offending[f"{site.where()} imports {site.top_level}"] = None
        for module in sorted(TRAINING_ONLY_CTR_CORE_MODULES):
            if site.module == module or site.module.startswith(module + "."):
                reason = TRAINING_ONLY_REASONS.get(module, "is training-only")
                offending[f"{site.where()} imports {module}, which {reason}"] = None
    assert not offending, (f"{package}: run-time code needs the training stack (move what it "
                           f"uses into a run-time module):\n" + "\n".join(offending))


def test_ctr_core_manifest_names_the_training_extras() -> None:
    """Who installs ctr_core from its manifest and then trains must learn where the rest
    comes from: one comment names the training extras and requirements.txt."""
    extras = set(TRAINING_ONLY_DEPENDENCIES.values())
    notes = [text for text in MANIFESTS["ctr_core"].comments
             if "training" in text.lower() and "requirements.txt" in text
             and extras <= {word.strip(".,;:()") for word in text.split()}]
    assert notes, (f"src/ctr_core/package.xml: add a comment naming the training-only extras "
                   f"{sorted(extras)}, installed from requirements.txt")


def test_training_extras_are_pinned() -> None:
    """The comment above sends the reader to requirements.txt: they must be there."""
    unpinned = {name for name in TRAINING_ONLY_DEPENDENCIES.values()
                if normalized(name) not in pinned_requirements()}
    assert not unpinned, f"requirements.txt does not pin {sorted(unpinned)}"
