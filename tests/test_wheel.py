"""The built wheel works on its own: train, evaluate and rank from an installed package, no checkout.

The wheel is built from a copy of the packaged sources and installed (``--no-deps``) into a fresh
venv. That venv gets the test environment's dependencies through a ``.pth`` line naming this
environment's site-packages: a path in a ``.pth`` file is only added to ``sys.path``, the ``.pth``
files inside it are not run, so an editable install of the checkout (a ``.pth`` hook) stays out.
(``venv --system-site-packages`` would not do: a venv is always based on the base interpreter,
not on the environment it is created from.) Every command runs in an empty folder with no
``PYTHONPATH``, and ``vltsafe_bench.__file__`` is checked to lie in the new venv.
"""
import json
import os
import shutil
import site
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]
PACKAGED = ("pyproject.toml", "README.md", "vltsafe_bench")


def _run(args, cwd, env, timeout=600):
    result = subprocess.run([str(a) for a in args], cwd=cwd, env=env, capture_output=True, text=True,
                            timeout=timeout)
    assert result.returncode == 0, f"{args} failed ({result.returncode}):\n{result.stdout}\n{result.stderr}"
    return result.stdout


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(bin folder of a venv holding only the wheel, environment to run it in, an empty work folder)."""
    root = tmp_path_factory.mktemp("wheel")
    source = root / "source"
    source.mkdir()
    for name in PACKAGED:  # a copy: building in place would leave build/ and *.egg-info in the checkout
        if (REPO / name).is_dir():
            shutil.copytree(REPO / name, source / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(REPO / name, source / name)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP")}
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--disable-pip-version-check",
          "-q", "-w", root / "dist", source], cwd=root, env=env)
    wheel, = (root / "dist").glob("vltsafe_bench-*.whl")

    venv = root / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", venv], cwd=root, env=env)
    python = venv / "bin" / "python"
    purelib = Path(_run([python, "-I", "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                        cwd=root, env=env).strip())
    (purelib / "test-dependencies.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    probe = "import importlib.util as u; print(u.find_spec('vltsafe_bench'), u.find_spec('torch') is not None)"
    assert _run([python, "-I", "-c", probe], cwd=root, env=env).split() == ["None", "True"]  # deps, no package
    _run([sys.executable, "-m", "pip", "--python", python, "install", "--no-deps", "--no-index",
          "--disable-pip-version-check", "-q", wheel], cwd=root, env=env)
    work = root / "work"
    work.mkdir()
    return venv / "bin", env, work


def test_the_wheel_holds_the_package_data_and_imports_from_the_new_venv(installed):
    bin_dir, env, work = installed
    code = ("import importlib.resources as r, vltsafe_bench, vltsafe_bench.training.presets.vltsafe as p, "
            "vltsafe_bench.planner.policy as q; "
            "print(vltsafe_bench.__file__); print(p.__file__); print(q.__file__); "
            "print(all(r.files('vltsafe_bench').joinpath(f).is_file() for f in "
            "('py.typed', 'data/eval_seeds.json', 'data/paper_numbers.json', 'data/specifier_scenes.json')))")
    package, presets, planner, data = _run([bin_dir / "python", "-I", "-c", code], cwd=work, env=env).split()
    venv = bin_dir.parent.resolve()
    assert all(Path(f).resolve().is_relative_to(venv) for f in (package, presets, planner))  # subpackages too
    assert data == "True"


def test_the_installed_command_trains_evaluates_and_ranks(installed):
    bin_dir, env, work = installed
    command = bin_dir / "vltsafe-bench"
    assert "train" in _run([command, "--help"], cwd=work, env=env)  # the console script is installed

    run = work / "run"
    _run([command, "train", "--method", "vltsafe", "--preset", "smoke", "--out", run, "--domain", "RandomConst",
          "--n-objects", "2", "--device", "cpu"], cwd=work, env=env)
    record = json.loads((run / "train.json").read_text())
    assert (record["method"], record["preset"], record["num_timesteps"]) == ("vltsafe", "smoke", 300)
    assert (run / "model.zip").is_file() and (run / "best.zip").is_file()

    results = work / "results"
    _run([command, "evaluate", "--method", "scripted", "--domain", "RandomConst", "--n-objects", "2",
          "--episodes", "2", "--workers", "1", "--no-progress", "--results", results], cwd=work, env=env)
    cell = results / "raw" / "scripted" / "RandomConst-N2"
    assert len((cell / "episodes.csv").read_text().splitlines()) == 1 + 2
    assert json.loads((cell / "run.json").read_text())["policy"]["method"] == "scripted"

    _run([command, "leaderboard", "--results", results], cwd=work, env=env)
    for name in ("leaderboard.md", "leaderboard.csv", "aggregate.csv"):
        assert (results / "leaderboards" / name).is_file(), name
