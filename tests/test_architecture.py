"""The shape of the code: plants decide their behaviour in their own modules, and no module cycle."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_no_plant_name_comparisons_and_no_import_cycles():
    result = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "check_architecture.py")], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "plant-name comparisons outside ppg_lerobot.plants: 0" in result.stdout
    assert "import cycles: 0" in result.stdout


def test_the_checker_finds_a_comparison_and_a_cycle(tmp_path):
    package = tmp_path / "ppg_lerobot"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "a.py").write_text("from . import b\n\ndef f(setup):\n    return setup.name == 'vines'\n")
    (package / "b.py").write_text("def g():\n    from .a import f\n    return f\n")
    result = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "check_architecture.py"), "--root", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 1
    assert "plant-name comparisons outside ppg_lerobot.plants: 1" in result.stdout
    assert "ppg_lerobot.a <-> ppg_lerobot.b" in result.stdout
