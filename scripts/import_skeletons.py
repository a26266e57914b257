"""Copy the skeleton facts the package needs from ../shared/skeletons into posefix/skeletons.

Run once when the shared skeleton files change:
    python scripts/import_skeletons.py ../shared/skeletons
"""

import json
import sys
from pathlib import Path

KEEP = {
    "cmu38": ["parents", "offsets", "offset_scale", "joint_names", "expmap_columns", "subset_25",
              "eval_ignore", "eval_equal", "fps_of_files"],
    "h36m32": ["parents", "offsets", "joint_names", "expmap_columns", "subset_22", "subset_17",
               "eval_ignore", "eval_equal", "fps_of_files"],
}


def main(source: Path) -> None:
    target = Path(__file__).resolve().parents[1] / "posefix" / "skeletons"
    for name, keys in KEEP.items():
        data = json.loads((source / f"{name}.json").read_text())
        kept = {key: data[key] for key in keys}
        kept["source"] = f"shared/skeletons/{name}.json"
        (target / f"{name}.json").write_text(json.dumps(kept, indent=1) + "\n")
        print(f"wrote {target / (name + '.json')}")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "../shared/skeletons"))
