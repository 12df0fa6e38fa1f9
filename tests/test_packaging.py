"""The installed package carries everything it needs: every subpackage and the config tree (issue 10)."""

import os
import subprocess
import sys
import sysconfig
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_pyproject_lists_every_package():
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "wbc").rglob("__init__.py")}
    assert found | {"wbc.conf"} == listed


def test_config_tree_is_read_through_the_package():
    from wbc.confio import CONF_DIR, options

    assert CONF_DIR.resolve() == (ROOT / "conf").resolve()  # this checkout's editable install
    assert options("reward") == ["baseline", "clamp"]


@pytest.mark.slow
def test_wheel_installs_and_runs_from_any_directory(tmp_path):
    """Build the wheel, install it (no deps) into a fresh venv that borrows this venv's third-party packages, and
    use it from a directory with no checkout: gym.make for every id and reward, a smoke training, an evaluation."""
    dist = tmp_path / "dist"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(dist),
                    str(ROOT)], check=True)
    wheel = next(dist.glob("wbc-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    assert "wbc/conf/config.yaml" in names and "wbc/conf/reward/clamp.yaml" in names
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    site = subprocess.run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], check=True,
                          capture_output=True, text=True).stdout.strip()
    # third-party packages from this venv, appended after the new venv's own site-packages (its .pth files, the
    # editable install of this checkout among them, are not processed)
    Path(site, "borrowed.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([py, "-m", "pip", "install", "--no-deps", "-q", str(wheel)], check=True)
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {**os.environ, "WANDB_MODE": "offline", "PYTHONPATH": ""}

    def run(*args: str) -> str:
        out = subprocess.run([py, *args], cwd=work, env=env, capture_output=True, text=True, timeout=600)
        assert out.returncode == 0, out.stderr[-3000:]
        return out.stdout + out.stderr

    probe = ("import gymnasium as gym, wbc, wbc.confio as c\n"
             "assert 'site-packages' in str(c.CONF_DIR), c.CONF_DIR\n"
             "for i in ('wbc/Corridor-v0', 'wbc/Gap-v0', 'wbc/GapTest-v0'):\n"
             "    for r in ('clamp', 'baseline'):\n"
             "        e = gym.make(i, reward=r); e.reset(seed=0); e.step(e.action_space.sample()); e.close()\n"
             "print('ok')")
    assert "ok" in run("-c", probe)
    run("-m", "wbc.run", "budget=smoke", "logger=csv", "progress=false", "hydra.run.dir=run")
    assert (work / "run" / "checkpoints" / "latest.pt").is_file()
    run("-m", "wbc.evaluate", "run=run", "tolerances=[0.5]", "episodes=2", "workers=1", "out=run/eval.json")
    assert (work / "run" / "eval.json").is_file()
