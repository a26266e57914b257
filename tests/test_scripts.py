"""The maintenance scripts behind the shipped weights run and say what they measured."""

import re
import subprocess
import sys

from conftest import REPO


def run_script(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(REPO / "scripts" / args[0]), *args[1:]], capture_output=True, text=True,
                          timeout=300, cwd=REPO)


def test_held_out_validation_scores_each_repairer_and_marks_one_that_trained_on_the_files(data_root):
    result = run_script("validate_held_out.py", "cmu25", "--file", "basketball/basketball_2", "--file", "walking/walking_5",
                        "--seeds", "1", "--cases", "--data", str(data_root))
    assert result.returncode == 0, result.stderr[-2000:]
    clean = float(re.search(r"80 ms ([\d.]+), 160 ms", result.stdout).group(1))
    repaired = float(re.search(r"cmu25: MLP 80 ms ([\d.]+)", result.stdout).group(1))
    assert 0 < clean <= repaired < 1.2 * clean  # repairing a leg-arm observation brings the forecast back near clean
    ends_exact = float(re.search(r"last two frames exact ([\d.]+)", result.stdout).group(1))
    assert ends_exact < repaired  # the last two frames carry the short-horizon excess
    assert "(trained on 1 of these files)" in result.stdout  # the shipped Repairer saw every train file
    assert "skipped, shorter than 75 frames: walking/walking_5" in result.stdout
    # --cases: every missing joint of the last frame falls in one case; where it was hidden only there and a
    # neighbour is seen, the repair knows that frame better than the MLP forecasting it from the clean past
    cases = re.findall(r"^  (\d\+? frames?) \| (yes|no) \| ([\d.]+)% \| ([\d.]+) \| ([\d.]+) \| (-?[\d.]+)$", result.stdout, re.M)
    assert len(cases) >= 4 and abs(sum(float(c[2]) for c in cases) - 100) < 0.5
    one_seen = next(c for c in cases if c[:2] == ("1 frame", "yes"))
    assert 0 < float(one_seen[3]) < float(one_seen[4])


def test_held_out_validation_needs_files_when_the_model_held_none_out(data_root):
    result = run_script("validate_held_out.py", "cmu25", "--data", str(data_root))
    assert result.returncode == 2 and "name the files with --file" in result.stderr
