"""Paths a bag's recorded configuration names (issue 28.3): shown, opened only where the operator
pointed.

A recorded flight names the files its bank was built from (the MMAE node's ``calibration_path``,
``rotor_params_path``). A bag is data from elsewhere, so such a path is never opened as it is
(relative to the current directory, or anywhere on the machine). ``hums analyze`` resolves it:

1. the file the operator passes for it (``--flown-calibration``, ``--rotor-params``), as given;
2. else a packaged file: ``package://<pkg>/<path>``, or an absolute path, that resolves (symlinks
   followed) inside the share directory of one of the project's packages;
3. else the file of the same name in the directory the operator gave (the flight directory or
   the bag directory), provided it resolves inside that directory (a symlink out is refused);
4. else refused, one line naming the recorded path and the option that opens it.
"""

from __future__ import annotations

from pathlib import Path

PACKAGES = ("hums_mmae", "hums_truth", "hums_sensors", "hums_runtime")


class RecordedPathError(ValueError):
    """A recorded path that is not opened (not packaged, not in the flight's directory)."""


def _inside(p: Path, root: Path) -> bool:
    try:
        return p.resolve().is_relative_to(root.resolve())
    except (OSError, RuntimeError):
        return False


def package_roots() -> list:
    from hums_runtime import environment

    roots = []
    for pkg in PACKAGES:
        try:
            roots.append(environment.package_share(pkg))
        except FileNotFoundError:
            pass
        src = environment.source_package_dir(pkg)
        if src is not None:
            roots.append(Path(src))
    return roots


def packaged_file(recorded: str) -> Path | None:
    """The packaged file ``recorded`` names (a package URI or an absolute path inside a
    package's share directory), or None."""
    from hums_runtime import environment

    if recorded.startswith("package://"):
        pkg, _, rel = recorded[len("package://"):].partition("/")
        if pkg not in PACKAGES or not rel:
            return None
        try:
            share = environment.package_share(pkg)
        except FileNotFoundError:
            return None
        p = share / rel
        return p if p.is_file() and any(_inside(p, r) for r in package_roots()) else None
    p = Path(recorded)
    if p.is_absolute() and p.is_file() and any(_inside(p, r) for r in package_roots()):
        return p
    return None


def flight_dirs(given) -> list:
    """The directory the operator named for a flight (a flight directory or a bag directory;
    nothing above it)."""
    g = Path(given)
    return [g if g.is_dir() else g.parent]


def resolve(recorded: str, given_bag, what: str, option: str, override: str | None = None
            ) -> str:
    """The file to open for the recorded path ``recorded`` ('' = none); RecordedPathError when
    it is neither passed, packaged nor in the flight's directory."""
    if override:
        if not Path(override).is_file():
            raise RecordedPathError(f"{option} {override}: no such file")
        return str(override)
    if not recorded:
        return ""
    pk = packaged_file(recorded)
    if pk is not None:
        return str(pk)
    name = Path(recorded.replace("package://", "", 1)).name
    for d in flight_dirs(given_bag):
        for cand in (d / name, d / "bag" / name):
            if name and cand.is_file() and _inside(cand, d):
                return str(cand)
    raise RecordedPathError(
        f"the flight names {what} {recorded[:200]!r}, which is not opened (a path recorded in a "
        f"bag is opened only among the packaged files or in the flight's own directory): pass "
        f"{option} PATH to use a file")
