"""The install's package list: every package folder is installed, under a name that cannot clash;
and what the wheel must carry besides Python files is there (the tests run against the wheel in CI)."""
import importlib
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
IMPORT_NAMES = ("cosim", "cosim_blocks", "cosim_fmus")


def package_folder(name):
    """Where the package is imported from: the source folder (editable) or site-packages (a wheel)."""
    return Path(importlib.import_module(name).__file__).resolve().parent


def test_every_package_folder_is_listed_under_its_import_name():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert config["package-dir"] == {"cosim_blocks": "blocks", "cosim_fmus": "fmus"}
    found = set()
    for name in IMPORT_NAMES:
        for init in package_folder(name).rglob("__init__.py"):
            parts = init.parent.relative_to(package_folder(name)).parts
            found.add(".".join((name, *parts)))
    assert sorted(found) == sorted(config["packages"])


def test_no_top_level_name_that_other_distributions_use():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert {p.split(".")[0] for p in config["packages"]} == {"cosim", "cosim_blocks", "cosim_fmus"}


def test_the_data_files_are_installed():
    blocks, fmus = package_folder("cosim_blocks"), package_folder("cosim_fmus")
    assert (blocks / "c" / "block.h").is_file() and len(list((blocks / "c").glob("*.c"))) >= 5
    assert list((blocks / "robot" / "c").glob("*.c"))
    for name in ("fmi2.c", "fmi3.c", "instance.c", "instance.h", "solver.c", "solver.h", "directional.c"):
        assert (fmus / "templates" / name).is_file(), name
    assert (fmus / "robot" / "robot_dynamics.c").is_file() and (fmus / "robot" / "robot_dynamics.h").is_file()
    assert (blocks / "robot" / "parameters.toml").is_file()
    assert (blocks / "robot" / "axes" / "ni_axes.toml").is_file()
    page = blocks / "robot" / "console" / "page"
    assert (page / "index.html").is_file() and list((page / "static" / "vendor").iterdir())
    engine = package_folder("cosim")
    for name in ("elk.bundled.js", "layout.js", "LICENSE-elkjs.md", "README"):     # cosim draw's ELK
        assert (engine / "draw" / "elk" / name).is_file(), name
    assert (engine / "live" / "static" / "diagram.js").is_file()
