"""The HRI and PGBIG examples and shims on the official code, when a copy of it is on this machine.

Point ``POSEFIX_HRI_CODE`` at a checkout of HisRepItself and ``POSEFIX_PGBIG_CODE`` at one of PGBIG
(unmodified; their own dependencies installed). Without them these tests are skipped and say why.
Each runs in a subprocess: both codebases name their packages ``model`` and ``utils``.
"""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
CODE = {"hri": "POSEFIX_HRI_CODE", "pgbig": "POSEFIX_PGBIG_CODE"}

# What the real modules do where a shim can go wrong; the stand-ins in posefix.testing must do the same.
BEHAVIOUR = """
import sys, torch
from posefix.adapters import HRIAdapter, PGBIGAdapter, cuda_calls_to
kind, code = sys.argv[1], sys.argv[2]
if code == "stand-in":
    from posefix.testing import AttModelStandIn as AttModel, MultiStageModelStandIn as MultiStageModel, pgbig_options
else:
    sys.path.insert(0, code)
    from posefix.testing import pgbig_options
    if kind == "hri":
        from model.AttModel import AttModel
    else:
        from model.stage_4 import MultiStageModel
if kind == "hri":
    net, adapter = AttModel(in_features=66, kernel_size=10, d_model=16, num_stage=2, dct_n=20), HRIAdapter
else:
    net, adapter = MultiStageModel(pgbig_options(66, "cpu")), PGBIGAdapter
src = torch.randn(1, 50, 66) * 100
def mapped(call):
    with cuda_calls_to("cpu"):
        return call()
calls = [("eval", lambda: net.eval()(src)), ("eval, .cuda() mapped", lambda: mapped(lambda: net.eval()(src))),
         ("train-batch-1, .cuda() mapped", lambda: mapped(lambda: net.train()(src)))]
for name, call in calls:
    try:
        call()
        print(name, "ok")
    except Exception as exc:
        print(name, type(exc).__name__, str(exc).splitlines()[0].split(", got")[0])
print("adapter", tuple(adapter(net.train(), "h36m22").predict(src.reshape(1, 50, 22, 3), 25).shape))
"""


def official_code(kind: str) -> str:
    path = os.environ.get(CODE[kind])
    if not path:
        pytest.skip(f"set {CODE[kind]} to a copy of the official {kind.upper()} code to run this test")
    if not Path(path).is_dir():
        pytest.fail(f"{CODE[kind]}={path} is not a folder")
    return path


def run(args: list[str], kind: str) -> str:
    result = subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=600, cwd=EXAMPLES)
    missing = re.search(r"ModuleNotFoundError: No module named '([^']+)'", result.stderr)
    if missing and not missing.group(1).startswith("posefix"):
        pytest.skip(f"the official {kind.upper()} code needs {missing.group(1)!r}, which is not installed here")
    assert result.returncode == 0, result.stderr
    return result.stdout


@pytest.mark.parametrize("kind", ["hri", "pgbig"])
def test_stand_ins_behave_like_the_official_modules(kind):
    real = run(["-c", BEHAVIOUR, kind, official_code(kind)], kind)
    stand_in = run(["-c", BEHAVIOUR, kind, "stand-in"], kind)
    assert real == stand_in
    assert "train-batch-1, .cuda() mapped ValueError Expected more than 1 value per channel when training" in real
    assert "adapter (1, 25, 22, 3)" in real


@pytest.mark.parametrize("kind", ["hri", "pgbig"])
def test_example_runs_on_the_official_code(kind):
    out = run([str(EXAMPLES / f"{kind}.py"), "--model-code", official_code(kind)], kind)
    assert "Repairer" in out or "repair r-ADE" in out
    if kind == "hri":
        assert "finite: True" in out
    numbers = [float(x) for x in re.findall(r"(\d+\.\d+) mm", out)]
    assert numbers and all(x == x and x < 1e4 for x in numbers)
