"""A missing optional dependency is one line naming the extra that installs it."""

from __future__ import annotations

import importlib
import sys

import pytest

from encircle import cli
from encircle.extras import EXTRA_OF, MissingExtraError


def _without(monkeypatch: pytest.MonkeyPatch, module: str, *reimported: str) -> None:
    """Makes `module` unimportable and forgets `reimported`, so their next import runs again."""
    for name in [m for m in sys.modules if m == module or m.startswith(module + ".")]:
        monkeypatch.setitem(sys.modules, name, None)
    monkeypatch.setitem(sys.modules, module, None)
    for name in reimported:
        monkeypatch.delitem(sys.modules, name, raising=False)


@pytest.mark.parametrize(
    ("module", "path", "extra"),
    [
        ("pettingzoo", "encircle.encircle_v1", "env"),
        ("gymnasium", "encircle.envs.pettingzoo_env", "env"),
        ("gymnasium", "encircle.envs.gym_env", "env"),
        ("stable_baselines3", "encircle.sb3", "train"),
        ("matplotlib", "encircle.visual.plotting", "plot"),
    ],
)
def test_import_names_the_extra(monkeypatch, module, path, extra) -> None:
    _without(
        monkeypatch,
        module,
        path,
        "encircle.encircle_v1",
        "encircle.envs.pettingzoo_env",
        "encircle.envs.gym_env",
    )
    with pytest.raises(MissingExtraError, match=rf"{path} needs {module}.*encircle\[{extra}\]"):
        importlib.import_module(path)


def test_the_cli_fails_in_one_line_naming_the_extra(monkeypatch, tmp_path, capsys) -> None:
    _without(monkeypatch, "matplotlib", "encircle.visual.plotting")
    code = cli.main(["run", "paper-six", "--duration", "1", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 1
    assert err.count("\n") == 1 and 'pip install "encircle[plot]"' in err, err
    assert not (tmp_path / "out" / "paper-six").exists()


def test_every_extra_named_exists_in_pyproject() -> None:
    from pathlib import Path

    from encircle.learning.experiment import tomllib

    pyproject = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())
    extras = set(pyproject["project"]["optional-dependencies"])
    # The sweep extra arrives with `encircle sweep`; every other one must exist.
    assert set(EXTRA_OF.values()) - {"sweep"} <= extras
