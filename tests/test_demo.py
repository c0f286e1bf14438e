import importlib.util
import json
from pathlib import Path

import cv2

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


def load_script(name: str):
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_demo_writes_the_strip_and_the_areas(tmp_path):
    summary = load_script("demo").main(
        ["--num-pushes", "2", "--n-vines", "8", "--output", str(tmp_path), "--seed", "1"]
    )
    strip = cv2.imread(str(tmp_path / "pushes.png"))
    assert strip is not None and strip.shape[0] > 2 * 400 and strip.shape[1] > 3 * 400  # 2 rows of 3 maps
    written = json.loads((tmp_path / "revealed.json").read_text())
    assert written == summary and len(written["pushes"]) == 2
    assert all(p["revealed_cm2"] >= 0 for p in written["pushes"])
    assert written["label_rule"] == "vines_all"
