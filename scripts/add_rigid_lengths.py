"""Write the rigid lengths of the CMU train split into a Repairer's config.json.

Training records them itself; this adds them to weights trained before the field existed:
    python scripts/add_rigid_lengths.py pretrained/cmu25-repairer
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from posefix.io.dataset import find_data_root
from posefix.rigid import find_rigid_lengths
from posefix.train.windows import training_windows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="a folder with config.json of a Repairer")
    parser.add_argument("--data", default=None, help="CMU-Mocap folder (default ../shared/data/cmu_mocap)")
    args = parser.parse_args()
    path = args.folder / "config.json"
    config = json.loads(path.read_text())
    if config.get("kind") != "repairer":
        raise SystemExit(f"{path}: kind is {config.get('kind')!r}, not a Repairer")
    windows = training_windows(find_data_root(args.data), length=config["window"], stride=10)
    config["rigid"] = find_rigid_lengths(windows).model_dump(mode="json")
    temporary = path.with_suffix(".json.tmp")
    temporary.write_text(json.dumps(config, indent=1))
    temporary.replace(path)
    print(f"{path}: {len(config['rigid']['pairs'])} rigid pairs")


if __name__ == "__main__":
    main()
