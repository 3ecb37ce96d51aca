"""The install's package list: every package folder is installed, under a name that cannot clash."""
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
IMPORT_NAMES = {"cosim": "cosim", "blocks": "cosim_blocks", "fmus": "cosim_fmus"}


def test_every_package_folder_is_listed_under_its_import_name():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert config["package-dir"] == {"cosim_blocks": "blocks", "cosim_fmus": "fmus"}
    found = set()
    for folder, name in IMPORT_NAMES.items():
        for init in (ROOT / folder).rglob("__init__.py"):
            parts = init.parent.relative_to(ROOT / folder).parts
            found.add(".".join((name, *parts)))
    assert sorted(found) == sorted(config["packages"])


def test_no_top_level_name_that_other_distributions_use():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert {p.split(".")[0] for p in config["packages"]} == {"cosim", "cosim_blocks", "cosim_fmus"}
